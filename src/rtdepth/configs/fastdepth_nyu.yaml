# FastDepth on NYU Depth v2, the paper's recipe: 224x224 input, SGD (momentum 0.9, weight decay 1e-4),
# lr 0.01 reduced by x0.2 every 5 epochs, batch 8, 20 epochs, L1 loss; Eigen crop, 1e-3-10 m.
# (The paper's encoder starts from ImageNet weights, which cannot be downloaded here: training starts from
# scratch unless model weights are loaded.)
model:
  name: fastdepth
  options: {min_depth: 0.1, max_depth: 10.0}
data:
  kind: nyu
  root: data/nyu
  train_split: train
  val_split: test
  size: 224x224
  fit: resize
  augment: ori+flip+rotate+scale+color
loss: {name: l1}
optim: {name: sgd, lr: 0.01, momentum: 0.9, weight_decay: 1.0e-4}
sched: {name: step, step_epochs: 5, gamma: 0.2}
train: {epochs: 20, batch_size: 8, num_workers: 8, seed: 0, best_metric: abs_rel, log_every: 50}
eval: {protocol: nyu, batch_size: 16}
out: runs/fastdepth_nyu
