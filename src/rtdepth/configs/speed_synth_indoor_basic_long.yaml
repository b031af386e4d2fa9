# The control arm of configs/speed_synth_indoor_rich_long.yaml: speed_synth_indoor trained further with the
# same budget (504 steps of batch 8), options (canonical camera f_c = 250) and schedule, on the same 48 rooms
# and camera paths (seed 0) rendered in the basic world (one field of view, a perfect camera, procedural
# textures only). The model is the one this run's own (basic-world) validation sequence picks.
model:
  name: speed
  init: speed_synth_indoor
  options: {canonical_focal: 250.0}
data:
  kind: folder
  root: data/basic_indoor_48
  train_split: train
  val_split: val
  size: 256x192
  fit: resize
  augment: ori+flip
  synthetic: {scene: indoor, sequences: 48, frames: 12, size: 256x192, seed: 0, world: basic}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 8, batch_size: 8, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 10}
eval: {protocol: none}
out: runs/synth_basic_long
