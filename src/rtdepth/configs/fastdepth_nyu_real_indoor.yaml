# The NYU-trained FastDepth (fastdepth_nyu_metric: the published weights with NYU's camera as its canonical
# camera, f_c = 199.12 px at 224x224) fine-tuned from those weights on 7-Scenes frames 0-299 with
# speed_real_indoor's recipe (loss, optimiser, schedule, augmentation, batch) at its own 224x224 input
# (docs/REAL.md "Real starts"; the rule and the step budget were fixed there before any run).
model:
  init: fastdepth_nyu_metric
data:
  kind: 7scenes
  root: ../shared/data/real/7scenes_400
  train_split: ":0:300"
  val_split: ":320:400:4"
  size: 224x224
  fit: resize
  augment: ori+flip+brightness+gamma+color
  options: {register: true, edge_margin: 2}
loss: {name: speed}
optim: {name: adam, lr: 3.0e-4, amsgrad: true, betas: [0.9, 0.999]}
sched: {name: cosine, min_lr: 1.0e-5}
train: {epochs: 2, batch_size: 4, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min,
        log_every: 5}
eval: {protocol: none}
out: runs/fastdepth_nyu_7scenes
