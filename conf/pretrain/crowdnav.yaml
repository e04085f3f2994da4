# DDPM pretraining of the planner on CrowdNav (the paper's "Backbone" row).
# planrl fit $(planrl configs pretrain crowdnav); needs the forecaster: planrl fit $(planrl configs forecaster crowdnav)
# The network is conf/model/crowdnav.yaml, the thresholds conf/eval/crowdnav.yaml.
run: {stage: pretrain}   # -> runs/pretrain/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.pretrain.PretrainModule
  init_args:
    net: {init_args: {dropout: 0.1}}   # the network is conf/model/<dataset>.yaml's; this is how it trains
    lr: 0.001
    # Validate with DDIM-20 (η = 1), the sampler every Table 1 row is evaluated with; 5x cheaper than
    # DDPM-100 per check (reports/out/regime_0.4s/studies/sampler_quality_pretrain_crowdnav_seed0.md).
    sampler: {kind: ddim, steps: 20, eta: 1.0}
data:
  batch_size: 256
  eval_batch_size: 1024
trainer:
  accelerator: cpu
  # 32 epochs, not 16: on val (8,192 windows, 3 seeds) collision / success / ADE go from 0.144 / 0.154 /
  # 0.430 to 0.108 / 0.194 / 0.389, and Ours on it improves on all three (reports/out/studies/backbone_probe_*.md).
  max_epochs: 32
  limit_train_batches: 200    # 51k windows per epoch, a fresh random third of train each epoch
  limit_val_batches: 2        # 2048 fixed val windows per check; `planrl test` uses the whole test split
  default_root_dir: ${out}
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: "${trainer.default_root_dir}", name: logs}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: best, monitor: val/ade, mode: min, save_last: true, enable_version_counter: false}
