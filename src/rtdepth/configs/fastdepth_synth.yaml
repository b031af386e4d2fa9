# FastDepth (Wofk et al., 2019) on the embedded synthetic indoor scenes: a few minutes on a CPU.
# Recipe as the paper's (SGD, momentum 0.9, weight decay 1e-4, L1 loss, 224x224 input), with the
# learning-rate steps (x0.2 every 5 epochs in the paper) compressed for a short run.
model:
  name: fastdepth
  options: {min_depth: 0.1, max_depth: 10.0}
data:
  kind: folder
  root: data/synth_indoor
  train_split: train
  val_split: val
  size: 224x224
  fit: resize
  augment: ori+flip
  synthetic: {scene: indoor, sequences: 6, frames: 16, size: 256x192, seed: 0}
loss: {name: l1}
optim: {name: sgd, lr: 0.01, momentum: 0.9, weight_decay: 1.0e-4}
sched: {name: step, step_epochs: 3, gamma: 0.2}
train: {epochs: 8, batch_size: 8, num_workers: 2, seed: 0, grad_clip: 5.0, best_metric: abs_rel, log_every: 5}
eval: {protocol: none}
out: runs/fastdepth_synth
