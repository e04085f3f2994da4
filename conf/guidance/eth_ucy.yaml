# The paper's "Backbone + guidance" baseline on ETH-UCY (ETH held out): the pretrained backbone sampled with
# gradient guidance by the collision cost against the forecasts F̂ (Dhariwal & Nichol 2021; cost of
# Kedia et al. 2023). Nothing is trained: planrl test $(planrl configs guidance eth_ucy)
run: {stage: guidance}   # -> runs/guidance/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.guidance.GuidedPlannerModule
  init_args:
    init_ckpt: "${run_dir:${run.root},${run.profile},pretrain,${data.dataset},${run.backbone},${seed_everything}}/checkpoints/best.ckpt"   # this seed's backbone
    guidance_scale: 1.0     # make table1 substitutes the scale chosen on validation (planrl/experiments/guidance_scale.py)
    guidance_eps: 0.2       # the cost's band (Kedia et al.); its distance is collision_threshold
    # network: conf/model/eth_ucy.yaml, the backbone's (sampled in eval mode: no dropout)
data:
  batch_size: 256
  eval_batch_size: 1024
trainer:
  accelerator: cpu
  logger: false
  default_root_dir: ${out}
