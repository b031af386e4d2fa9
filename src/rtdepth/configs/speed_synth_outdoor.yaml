# SPEED (half width, speed_050) on the synthetic outdoor (road) world, 0.5-80 m, at the renderer's 256x192
# (the aspect of the synthetic test scenes), log-space depth map (log_sigmoid) with the head's bias starting
# at the training set's median depth, canonical-camera transform (f_c = 250 px at the input), SigLoss (log
# depth: suits the 160:1 range). fp32: bf16 autocast is emulated and ~7x slower on an AVX2-only CPU
# (docs/REAL.md). 48 streets x 16 frames (42 train, 1 val, 5 test sequences by the renderer's split:
# 672 training frames, 84 steps per epoch, 1008 steps in all), rendered into data.root on first use (about a minute).
model:
  name: speed_050
  options: {min_depth: 0.5, max_depth: 80.0, input_size: [192, 256], depth_map: log_sigmoid, canonical_focal: 250.0}
  init_depth: data
data:
  kind: folder
  root: data/ship_outdoor_256
  train_split: train
  val_split: val
  size: 256x192
  fit: resize
  augment: ori+flip+brightness+gamma+color
  synthetic: {scene: outdoor, sequences: 48, frames: 16, size: 256x192, seed: 0}
loss: {name: sig}
optim: {name: adam, lr: 1.0e-3, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 12, batch_size: 8, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 10}
eval: {protocol: none}
out: runs/speed_synth_outdoor
