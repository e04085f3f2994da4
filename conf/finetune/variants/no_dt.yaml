# Dynamic thresholding off (Table 4 "w/o DT"): rewards use the fixed model.init_args.reward_thresholds.
# planrl fit -c conf/finetune/crowdnav.yaml -c conf/finetune/variants/no_dt.yaml
# (trainer.callbacks is a list: this file replaces the whole list, so the checkpoint callback is repeated.)
trainer:
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {filename: last-iter, every_n_epochs: 1, save_last: true, enable_version_counter: false}
