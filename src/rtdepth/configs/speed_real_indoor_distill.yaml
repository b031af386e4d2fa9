# speed_real_indoor's recipe distilled from the NYU-trained FastDepth (docs/REAL.md "Real starts"): the student
# starts from speed_synth_indoor and learns, on 7-Scenes frames 0-299, 0.5 x SPEED's loss against the teacher's
# depth (fastdepth_nyu_metric through the predict contract with each sample's K) + 0.5 x SPEED's loss against
# the ground truth (rtdepth.engine.distill). train.teacher_weight=1.0: the teacher alone (the depth unused).
# The rule and the step budget of the comparison were fixed in docs/REAL.md before any run.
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
train: {epochs: 2, batch_size: 4, num_workers: 0, seed: 0, cpu_bf16: false, best_metric: abs_rel, best_mode: min,
        log_every: 5, teacher: fastdepth_nyu_metric, teacher_weight: 0.5}
eval: {protocol: none}
out: runs/speed_real_distill
