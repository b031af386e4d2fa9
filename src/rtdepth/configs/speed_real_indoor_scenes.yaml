# speed_real_indoor_aug_ema.yaml (augmented fine-tune, final weight average) with three more real scenes and
# cameras in the training mix: TUM fr1/desk (9 frames, fr1 camera, a desk close-up), five NYU-like Kinect
# frames (518 px, rooms to 9.8 m) and five ICL-NUIM living-room frames (481 px, photoreal), oversampled
# (repeat 4, 8, 8: 116 of 416 samples per pass) beside the 300 7-Scenes frames. Every fine-tune on the one
# 7-Scenes scene learned that scene's depth range, not distance (docs/REAL.md, "Where δ1 is lost"); these
# are the only other real scenes on disk. 300 steps of batch 4 (4 epochs cut to 75 steps), the final
# average measured, no checkpoint picked. TUM fr3/cabinet stays unseen by training and by the decision.
#
# Rule fixed before any run of it was measured (docs/REAL.md, "More real scenes"):
#   A. leave one set out: three fold runs, each with two of the three extra sets in the mix (seed 0), each
#      measured on the set it left out. Unscaled abs_rel on the held-out set must be lower than the shipped
#      model's on at least 2 of the 3 folds, and the mean over the folds at least 0.03 lower than the shipped
#      model's mean over the same three sets (0.477, 0.432, 0.340: 0.416);
#   B. the all-sets run (this file, seed 0) must be no worse than the shipped model on the 7-Scenes
#      validation frames by more than 0.03 (0.281 + 0.03).
# If A and B hold, this file's seed-0 run replaces speed_real_indoor; seed 1 is run for the spread only.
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
    - {kind: tum, root: ../shared/fixtures/real/tum_fr1_desk, split: "", options: {associations: associations.txt}, repeat: 4}
    - {kind: frames, root: ../shared/data/real/nyu_like_5, split: "", options: {intrinsics: [518.0, 519.0, 325.5, 253.5], depth_scale: 1000.0}, repeat: 8}
    - {kind: frames, root: ../shared/data/real/icl_nuim_5, split: "", options: {intrinsics: [481.2, -480.0, 319.5, 239.5], depth_scale: 5000.0}, repeat: 8}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 4, max_steps_per_epoch: 75, ema: 0.99, batch_size: 4, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/real_scenes
