name: quick
candidates:
- name: speed_96x128
  options:
    min_depth: 0.5
    max_depth: 80.0
  pretrained: null
  train: true
  align: null
  label: null
- name: speed_050
  options:
    input_size:
    - 96
    - 128
    min_depth: 0.5
    max_depth: 80.0
  pretrained: null
  train: true
  align: null
  label: null
- name: fastdepth
  options:
    input_size:
    - 96
    - 128
    min_depth: 0.5
    max_depth: 80.0
  pretrained: null
  train: true
  align: null
  label: null
data:
  kind: folder
  root: null
  train_split: train
  val_split: val
  size: null
  fit: resize
  options: {}
  augment_options: {}
  synthetic:
    scene: outdoor
    sequences: 5
    frames: 6
    size: 128x96
    seed: 0
    split: null
    world: basic
training:
  epochs: 4
  batch_size: 4
  max_steps_per_epoch: 12
  num_workers: 0
  device: auto
  grad_clip: null
  val_every: 1
  cpu_bf16: false
  optim:
    name: adam
    lr: 0.005
    weight_decay: 0.0
    amsgrad: true
    betas:
    - 0.9
    - 0.999
    momentum: 0.9
    nesterov: false
  sched:
    name: none
    pct_start: 0.3
    div_factor: 25.0
    final_div_factor: 10000.0
    anneal: cos
    min_lr: 0.0
    step_epochs: 10
    gamma: 0.1
    power: 0.9
  step1: null
  step2: null
recipes:
- ori
- ori+flip
- ori+flip+mask+cutflip
losses:
- name: sig
  options:
    warm_iter: 4
  label: SigL
- name: berhu
  options: {}
  label: BerhuL
schemes:
- fp32
- fp16
- prune:0.1
- int8
step2_init: scratch
step2_models: best
compression:
  calib_split: train
  calib_samples: 8
  finetune: null
budgets:
  gamma: 0.65
  tau_ms: 50.0
  size_mb: 20.0
target:
  backend: torch
  precision: null
  threads: 1
  runs: 20
  warmup: 3
  provider: null
  fresh_process: false
eval:
  protocol: none
  batch_size: 4
  min_depth: null
  max_depth: null
seed: 0
executor:
  kind: local
  workers: null
  threads: null
  address: null
