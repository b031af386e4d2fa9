# EMTNet on KITTI (Eigen split), the paper's recipe (Sec. 4.2): random crops of 320x1056 with rotation
# (+-2.5 deg), gamma [0.9, 1.1], brightness [0.9, 1.1], colour [0.9, 1.1] and horizontal flips; AdamW with
# weight decay 0.1, max lr 3.75e-4, OneCycle with 30 % warm-up (max_lr/25 -> max_lr -> max_lr/100);
# 200 epochs, batch 10; scale-invariant loss. The paper tests at the original 375x1242: the model's native
# size is set to 384x1248 (the nearest multiple of 32), Garg crop, 1e-3-80 m.
model:
  name: emtnet
  options: {input_size: [384, 1248], min_depth: 0.001, max_depth: 80.0}
data:
  kind: kitti
  root: data/kitti
  train_split: train
  val_split: test
  size: 1056x320
  fit: crop
  augment: ori+flip+rotate+gamma+brightness+color
  augment_p: 0.5
  augment_options: {rotate_degrees: 2.5, gamma_range: [0.9, 1.1], brightness_range: [0.9, 1.1],
                    color_range: [0.9, 1.1]}
loss: {name: si, options: {alpha: 10.0, lam: 0.85}}
optim: {name: adamw, lr: 3.75e-4, weight_decay: 0.1, amsgrad: false}
sched: {name: onecycle, pct_start: 0.3, div_factor: 25.0, final_div_factor: 4.0}
train: {epochs: 200, batch_size: 10, num_workers: 8, seed: 0, best_metric: abs_rel, log_every: 50}
eval: {protocol: kitti_eigen, batch_size: 4}
out: runs/emtnet_kitti
