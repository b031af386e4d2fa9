# SPEED fine-tuned on real Kinect frames mixed with rich synthetic rooms in one run: the shipped synthetic
# indoor model (model.init) trained on 7-Scenes frames 0-299 (as configs/speed_real_indoor.yaml: registered,
# edge margin 2, validation on every 4th of frames 320-399) plus 240 rich-world frames (data.mix: varied
# fields of view 50-90 deg and camera effects, depth 0.1-10 m), with the canonical-camera transform.
# 600 optimisation steps of batch 4 (5 epochs x 120 of the 135 steps), the steps that the real-only run
# (speed_real_indoor.yaml) had done when it was stopped at epoch 8, so the two compare the data at an equal
# budget. Model selection on the 7-Scenes validation split only.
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
  augment: ori+flip+brightness+gamma+color
  options: {register: true, edge_margin: 2}
  mix:
    - kind: folder
      root: data/rich_indoor_mix
      split: train
      synthetic: {scene: indoor, sequences: 10, frames: 24, size: 256x192, seed: 7, split: train, world: rich}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 5, max_steps_per_epoch: 120, batch_size: 4, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/speed_real_indoor_mix
