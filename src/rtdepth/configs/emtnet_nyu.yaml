# EMTNet on NYU Depth v2, the paper's recipe (Sec. 4.2): random crops of 416x544 with rotation (+-2.5 deg),
# gamma [0.9, 1.1], brightness [0.75, 1.25], colour [0.9, 1.1] and horizontal flips; AdamW with weight
# decay 0.1, max lr 5e-4, OneCycle: 30 % warm-up from max_lr/25, cosine annealing to max_lr/100;
# 200 epochs, batch 10; the scale-invariant loss (Eq. 8, alpha = 10, lambda = 0.85); tested at 480x640.
model:
  name: emtnet
  options: {input_size: [480, 640], min_depth: 0.001, max_depth: 10.0}
data:
  kind: nyu
  root: data/nyu
  train_split: train
  val_split: test
  size: 544x416
  fit: crop
  augment: ori+flip+rotate+gamma+brightness+color
  augment_p: 0.5
  augment_options: {rotate_degrees: 2.5, gamma_range: [0.9, 1.1], brightness_range: [0.75, 1.25],
                    color_range: [0.9, 1.1]}
loss: {name: si, options: {alpha: 10.0, lam: 0.85}}
optim: {name: adamw, lr: 5.0e-4, weight_decay: 0.1, amsgrad: false}
sched: {name: onecycle, pct_start: 0.3, div_factor: 25.0, final_div_factor: 4.0}
train: {epochs: 200, batch_size: 10, num_workers: 8, seed: 0, best_metric: abs_rel, log_every: 50}
eval: {protocol: nyu, batch_size: 8}
out: runs/emtnet_nyu
