# The control arm of the rich-world ablation: speed_synth_indoor trained further, with the same budget, model
# options and schedule as configs/speed_synth_indoor_rich.yaml, on the basic world it was trained on (seed 0:
# the same rooms and camera paths, one field of view, a perfect camera).
model:
  name: speed
  init: speed_synth_indoor
  options: {canonical_focal: 250.0}
data:
  kind: folder
  root: data/basic_indoor
  train_split: train
  val_split: val
  size: 256x192
  fit: resize
  augment: ori+flip
  synthetic: {scene: indoor, sequences: 12, frames: 24, size: 256x192, seed: 0, world: basic}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 3, batch_size: 8, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/speed_synth_indoor_basic
