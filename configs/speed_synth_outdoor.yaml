# SPEED (half width, speed_050) on the synthetic outdoor (road) world, 0.5-80 m, 384x128 input (KITTI's aspect), log-space depth map,
# canonical-camera transform (f_c = 250 px at the input). Rendered into data.root on first use.
model:
  name: speed_050
  options: {min_depth: 0.5, max_depth: 80.0, input_size: [128, 384], canonical_focal: 250.0}
data:
  kind: folder
  root: data/ship_outdoor
  train_split: train
  val_split: val
  size: 384x128
  fit: resize
  augment: ori+flip+brightness+gamma+color
  synthetic: {scene: outdoor, sequences: 12, frames: 24, size: 384x128, seed: 0}
loss: {name: speed}
optim: {name: adam, lr: 1.0e-3, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 6, batch_size: 8, num_workers: 0, seed: 0, cpu_bf16: true, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/speed_synth_outdoor
