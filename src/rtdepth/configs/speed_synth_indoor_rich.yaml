# speed_synth_indoor trained further on the rich synthetic world (world: rich: per-sequence field of view
# 50-90 deg, lens blur, vignetting, exposure, noise, tone curve, JPEG) with the canonical-camera transform
# (f_c = 250 px). Seed 0 renders the same rooms and camera paths as the basic-world data that
# speed_synth_indoor was trained on (12 sequences x 24 frames, split by sequence), so this run and
# configs/speed_synth_indoor_basic.yaml (the same budget on the basic world) are the rich-world ablation.
model:
  name: speed
  init: speed_synth_indoor
  options: {canonical_focal: 250.0}
data:
  kind: folder
  root: data/rich_indoor
  train_split: train
  val_split: val
  size: 256x192
  fit: resize
  augment: ori+flip
  synthetic: {scene: indoor, sequences: 12, frames: 24, size: 256x192, seed: 0, world: rich}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 3, batch_size: 8, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/speed_synth_indoor_rich
