# SPEED fine-tuned on real Kinect frames: the shipped synthetic indoor model (model.init) trained further on
# 300 of the 400 contiguous 7-Scenes frames in ../shared/data/real/7scenes_400 (frames 0-299; validation on
# every 4th of frames 320-399, a 20-frame gap against near-duplicates), with the canonical-camera transform
# (rtdepth.models.canonical: the network predicts d·f_c/f, f = fx at the input). Depth edges are masked
# (edge_margin) and depth is registered onto the colour pixels (register), as 7-Scenes colour and depth are not registered. Zero-shot figures on other real
# cameras: benchmarks/real_zero_shot.py (docs/REAL.md).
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
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 16, batch_size: 4, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min, log_every: 5}
eval: {protocol: none}
out: runs/speed_real_indoor
