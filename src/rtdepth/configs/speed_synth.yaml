# SPEED (Papa et al., 2023) on the embedded synthetic indoor scenes: trains in a few minutes on a CPU.
# Recipe as the paper's (Adam + AMSGrad, beta = (0.9, 0.999), Hu et al.'s loss, 192x256 input, 0.1-10 m);
# the learning rate is raised to 1e-3 and the schedule shortened for a 96-frame dataset.
# The dataset is rendered into data.root on first use.
model:
  name: speed
  options: {min_depth: 0.1, max_depth: 10.0}
data:
  kind: folder
  root: data/synth_indoor
  train_split: train
  val_split: val
  size: 256x192
  fit: resize
  augment: ori+flip
  synthetic: {scene: indoor, sequences: 6, frames: 16, size: 256x192, seed: 0}
loss: {name: speed}
optim: {name: adam, lr: 1.0e-3, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 15, batch_size: 8, num_workers: 2, seed: 0, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/speed_synth
