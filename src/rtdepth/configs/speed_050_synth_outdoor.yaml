# SPEED-0.5 (MobileNet width 0.5) at 96x128 on the embedded synthetic outdoor streets (0.5-80 m): the
# outdoor expert of the router (docs/ROUTING.md). SigLoss (log depth) suits the 160:1 depth range; a small,
# fast model so that routing to it is cheap. Trains in about 12 minutes on one shared CPU core.
model:
  name: speed_050
  options: {input_size: [96, 128], min_depth: 0.5, max_depth: 80.0}
data:
  kind: folder
  root: data/synth_outdoor_train
  train_split: train
  val_split: val
  size: 128x96
  fit: resize
  augment: ori+flip
  synthetic: {scene: outdoor, sequences: 16, frames: 20, size: 256x192, seed: 500}
loss: {name: sig}
optim: {name: adam, lr: 1.0e-3, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 30, batch_size: 8, num_workers: 0, seed: 0, best_metric: abs_rel, best_mode: min, log_every: 10}
eval: {protocol: none}
out: runs/speed_050_outdoor
