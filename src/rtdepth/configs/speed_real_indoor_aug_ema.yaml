# configs/speed_real_indoor_aug.yaml with an exponential moving average of the weights (train.ema = 0.99, about
# the last 100 of the 300 steps): the average is validated and saved, and the run's model is its final
# average (no checkpoint picked by the in-scene validation split, which does not predict other cameras:
# docs/REAL.md). Weight averaging along the trajectory is what SWAD (Cha et al., NeurIPS 2021) found to
# generalise across domains better than any single checkpoint.
#
# The aug recipe: speed_real_indoor's fine-tuning (configs/speed_real_indoor.yaml) with stronger augmentation of the real
# frames: "focal" zooms about the centre with depth kept and fx·s (a lens up to 1.4x longer, so the
# canonical-camera transform sees many focal lengths: rtdepth.data.augment.focal), wider exposure / colour
# jitter and sensor noise, each technique applied with probability 0.5. 4 epochs (300 steps of batch 4),
# the epoch picked on the 7-Scenes validation split (docs/REAL.md).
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
    focal_range: [1.0, 1.4]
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
out: runs/real_aug_ema
