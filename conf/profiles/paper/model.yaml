# PROFILE=paper: MID's paper-size denoiser (Gu et al. 2022: d_model 512, 4 heads, ff 1024, 3 layers) over a
# wider scene encoder (hidden 128: a 256-d context without the goal, as MID's). For a GPU or a cluster; the
# CPU default is conf/model/<dataset>.yaml. Composed after it, for pretraining, DDPO and guidance alike, so a
# fine-tune keeps its backbone's network.
model:
  init_args:
    net:
      init_args:
        hidden: 128
        d_model: 512
        nhead: 4
        dim_feedforward: 1024
        num_layers: 3
