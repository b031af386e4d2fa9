# SPEED-0.5 at 96x128 on synthetic indoor rooms and outdoor streets together (0.1-80 m), 60 % of the frames
# degraded (noise, blur, low light; benchmarks/route_data.py writes data/route/expert/robust) plus photometric
# augmentation: the robust expert of the router (docs/ROUTING.md). Run `python benchmarks/route_data.py` first.
model:
  name: speed_050
  options: {input_size: [96, 128], min_depth: 0.1, max_depth: 80.0}
data:
  kind: folder
  root: data/route/expert/robust
  train_split: train
  val_split: val
  size: 128x96
  fit: resize
  augment: ori+flip+noise+brightness
  augment_p: 0.5
  augment_options: {noise_std_range: [0.005, 0.06], brightness_range: [0.4, 1.2]}
loss: {name: sig}
optim: {name: adam, lr: 1.0e-3, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 30, batch_size: 8, num_workers: 0, seed: 0, best_metric: abs_rel, best_mode: min, log_every: 10}
eval: {protocol: none}
out: runs/speed_050_robust
