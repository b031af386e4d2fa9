# speed_real_indoor_aug_ema.yaml with the focal-length zoom widened to zoom-OUT: s drawn log-uniformly from
# [0.5, 1.4] (p = 0.5), i.e. the same 7-Scenes frames through a lens up to 2x wider, the border outside the
# frame invalid. With the canonical camera the label d·f_c/f grows by 1/s as the apparent size shrinks by s,
# so the one training scene (depth 0.8-3.6 m) also teaches canonical depths up to 2x its farthest wall:
# every fine-tune so far predicted fr3/cabinet's pixels beyond 2.5 m at about half their depth
# (benchmarks/real_depth_bins.py). Measured by the final weight average (train.ema), no checkpoint picked.
#
# Rule fixed before measuring (docs/REAL.md, "Zoom-out"): the recipe replaces the shipped model only if the
# mean of its two seeds (train.seed=0,1) is better than the shipped model on the 7-Scenes validation frames
# AND lower by at least 0.03 (the seed spread) on the mean unscaled abs_rel of the four other-camera sets
# (TUM fr1/desk, NYU-like, NYU, ICL-NUIM); then the seed with the lower other-camera mean ships.
# TUM fr3/cabinet decides nothing: it is the reported test set.
model:
  name: speed
  init: speed_synth_indoor
  options: {canonical_focal: 250.0}
data:
  kind: 7scenes
  root: ../shared/data/real/7scenes_400
  train_split: ":0:300"
  val_split: ":320:400:4"
  size: 256x192
  fit: resize
  augment: ori+flip+focal+brightness+gamma+color+noise
  augment_options:
    focal_range: [0.5, 1.4]
    brightness_range: [0.75, 1.25]
    gamma_range: [0.8, 1.25]
    color_range: [0.9, 1.1]
    saturation_range: [0.7, 1.3]
    noise_std_range: [0.005, 0.02]
  options: {register: true, edge_margin: 2}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 4, ema: 0.99, batch_size: 4, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/real_zo
