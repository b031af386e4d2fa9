# speed_synth_indoor trained further, longer, on the rich synthetic world with real photo textures
# (world: rich: per-sequence field of view 50-90 deg, lens blur, vignetting, exposure, noise, tone curve, JPEG,
# and about a third of the materials textured with skimage.data photographs) and the canonical-camera
# transform (f_c = 250 px). 48 rooms x 12 frames (seed 0; 42 train, 1 val, 5 test sequences: 504 training
# frames, 63 steps of batch 8 per epoch, 504 steps in all), rendered into data.root on first use.
# The model is the one this run's own (rich-world) validation sequence picks; docs/REAL.md compares it with
# the shipped speed_synth_indoor on the synthetic indoor test and zero-shot on real frames.
model:
  name: speed
  init: speed_synth_indoor
  options: {canonical_focal: 250.0}
data:
  kind: folder
  root: data/rich_photo_indoor
  train_split: train
  val_split: val
  size: 256x192
  fit: resize
  augment: ori+flip
  synthetic: {scene: indoor, sequences: 48, frames: 12, size: 256x192, seed: 0, world: rich}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 8, batch_size: 8, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 10}
eval: {protocol: none}
out: runs/synth_rich_long
