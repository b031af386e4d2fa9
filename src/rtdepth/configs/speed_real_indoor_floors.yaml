# speed_real_indoor_aug_ema.yaml (augmented fine-tune, final weight average) with rendered floor views in the
# mix: 64 synthetic frames (8 rooms x 8, seed 31, basic world) with `floor_views`: plain, untextured floors
# and the camera pitched 25-45 deg down, objects standing on the floor. The shipped model renders TUM
# fr3/cabinet (a camera looking down at a cabinet on a plain floor) almost flat: none of its training views
# has its depth structure in a large plain floor (docs/REAL.md, "Where δ1 is lost"). 64 of 364 samples per
# pass are synthetic (18 %); 300 steps of batch 4 (4 epochs cut to 75 steps), the final average measured.
#
# Rule fixed before any run of it was measured (docs/REAL.md, "Floor views"), the zoom-out rule: replace
# speed_real_indoor only if the mean of seeds 0 and 1 (train.seed) is better than the shipped model on the
# 7-Scenes validation frames (0.281) AND at least 0.03 lower on the mean unscaled abs_rel of the four
# other-camera sets (TUM fr1/desk, NYU-like, NYU, ICL-NUIM; shipped 0.428); then the seed with the lower
# other-camera mean ships. TUM fr3/cabinet decides nothing: it is the reported test set.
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
  mix:
    - kind: folder
      root: data/floor_views
      split: train
      synthetic: {scene: indoor, sequences: 8, frames: 8, size: 256x192, seed: 31, split: train, floor_views: true}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 4, max_steps_per_epoch: 75, ema: 0.99, batch_size: 4, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/real_floors
