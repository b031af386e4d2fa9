# SPEED on NYU Depth v2, the paper's recipe: 192x256 input, Adam with AMSGrad, lr 1e-4,
# beta = (0.9, 0.999), batch 16, 25 epochs, Hu et al.'s loss (depth + Sobel gradient + normal);
# evaluated on the 654 test frames with the Eigen crop, 1e-3-10 m.
model:
  name: speed
  options: {min_depth: 0.1, max_depth: 10.0}
data:
  kind: nyu
  root: data/nyu
  train_split: train
  val_split: test
  size: 256x192
  fit: resize
loss: {name: speed}
optim: {name: adam, lr: 1.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: none}
train: {epochs: 25, batch_size: 16, num_workers: 8, seed: 0, best_metric: abs_rel, log_every: 50}
eval: {protocol: nyu, batch_size: 16}
out: runs/speed_nyu
