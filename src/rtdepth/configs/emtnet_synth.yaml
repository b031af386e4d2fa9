# EMTNet (Yan et al., 2023) on the embedded synthetic indoor scenes, at 192x256 so that it runs on a CPU.
# Recipe as the paper's: AdamW (weight decay 0.1), OneCycle with 30 % warm-up from max_lr/25 and cosine
# annealing to max_lr/100, the scale-invariant loss (alpha = 10, lambda = 0.85), flip/rotation/gamma/
# brightness/colour augmentation; epochs and batch scaled down.
model:
  name: emtnet
  options: {input_size: [192, 256], min_depth: 0.001, max_depth: 10.0}
data:
  kind: folder
  root: data/synth_indoor
  train_split: train
  val_split: val
  size: 256x192
  fit: resize
  augment: ori+flip+rotate+gamma+brightness+color
  augment_options: {rotate_degrees: 2.5, gamma_range: [0.9, 1.1], brightness_range: [0.75, 1.25],
                    color_range: [0.9, 1.1]}
  synthetic: {scene: indoor, sequences: 6, frames: 16, size: 256x192, seed: 0}
loss: {name: si, options: {alpha: 10.0, lam: 0.85}}
optim: {name: adamw, lr: 5.0e-4, weight_decay: 0.1, amsgrad: false}
sched: {name: onecycle, pct_start: 0.3, div_factor: 25.0, final_div_factor: 4.0}
train: {epochs: 6, batch_size: 4, num_workers: 2, seed: 0, best_metric: abs_rel, log_every: 5}
eval: {protocol: none}
out: runs/emtnet_synth
