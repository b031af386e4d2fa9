# speed_real_indoor_aug.yaml (stronger augmentation of the real frames) with a small share of rich-world
# synthetic rooms in the mix: the 300 real frames listed twice (data.mix repeat: the main split + one more
# copy, each copy augmented differently) plus 48 rendered frames (4 rooms x 12 frames, fields of view 50-90
# deg and camera effects, seed 11): 648 samples of which 7 % synthetic, against the 44 % of
# speed_real_indoor_mix.yaml. 300 steps of batch 4 (4 epochs cut to 75 steps), selection on the 7-Scenes
# validation split only.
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
    - kind: 7scenes
      root: ../shared/data/real/7scenes_400
      split: ":0:300"
      options: {register: true, edge_margin: 2}
    - kind: folder
      root: data/rich_indoor_small
      split: train
      synthetic: {scene: indoor, sequences: 4, frames: 12, size: 256x192, seed: 11, split: train, world: rich}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 4, max_steps_per_epoch: 75, batch_size: 4, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/real_aug_mix
