# DDPM pretraining of the planner on ETH-UCY (ETH held out) — the paper's "Backbone" row.
# planrl fit $(planrl configs pretrain eth_ucy); needs the forecaster: planrl fit $(planrl configs forecaster eth_ucy)
# The network is conf/model/eth_ucy.yaml, the thresholds conf/eval/eth_ucy.yaml.
run: {stage: pretrain}   # -> runs/pretrain/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.pretrain.PretrainModule
  init_args:
    net: {init_args: {dropout: 0.1}}   # the network is conf/model/<dataset>.yaml's; this is how it trains
    lr: 0.001
    # Validate with DDIM-20 (η = 1), the sampler every Table 1 row is tested with, as CrowdNav's pretraining
    # does. Against MID's DDPM-100 (conf/variants/eth_val_ddpm100.yaml) it halves the stage's wall, and the
    # checkpoints it keeps are no worse on the whole val split (reports/out/studies/eth_val_sampler_ab.md).
    sampler: {kind: ddim, steps: 20, eta: 1.0}
data:
  batch_size: 256
  eval_batch_size: 1024
trainer:
  accelerator: cpu
  max_epochs: 16
  limit_val_batches: 2
  default_root_dir: ${out}
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: "${trainer.default_root_dir}", name: logs}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: best, monitor: val/ade, mode: min, save_last: true, enable_version_counter: false}
