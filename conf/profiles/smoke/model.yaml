# PROFILE=smoke: a toy denoiser (K = 20 steps, so DDIM-20 validation and rollouts still fit), shared by
# pretraining, DDPO and guidance as conf/model/<dataset>.yaml is.
model:
  init_args:
    net:
      init_args:
        hidden: 16
        d_model: 16
        nhead: 4
        dim_feedforward: 32
        num_layers: 1
        num_steps: 20
