# indoor_robot: a slow indoor delivery robot (RMS paper §5.1 and §6.3: static, consistent surroundings, so
# the paper finds the lightest model suitable): NYU Depth v2 (data/nyu; override data.root), Eigen crop,
# 1e-3-10 m, 192x256 inputs; gamma 0.16 (the level of the light NYU models: FastDepth, SPEED), tau 200 ms,
# 50 MB, on 2 CPU threads with ONNX Runtime. Recipes: the Table 3 rows without scale/noise combinations that
# hurt in the paper; the paper's losses and schemes.
name: indoor_robot
candidates:
  - {name: speed, options: {input_size: [192, 256], min_depth: 0.001, max_depth: 10.0}}
  - {name: speed_050, options: {input_size: [192, 256], min_depth: 0.001, max_depth: 10.0}}
  - {name: fastdepth, options: {input_size: [192, 256], min_depth: 0.001, max_depth: 10.0}}
  - {name: monodepth, options: {input_size: [192, 256], min_depth: 0.001, max_depth: 10.0}}
data:
  kind: nyu
  root: data/nyu
  train_split: train
  val_split: test
  size: 256x192
training:
  epochs: 20
  batch_size: 4
  num_workers: 4
  optim: {name: adam, lr: 1.0e-4, amsgrad: false}
recipes:
  - ori
  - ori+flip
  - ori+rotate
  - ori+mask
  - ori+mask_scale
  - ori+flip+mask
  - ori+flip+mask+cutflip
  - ori+flip+mask+rotate+cutflip
  - ori+mask+mask_scale+cutflip
losses:
  - {name: sig, label: SigL}
  - {name: berhu, label: BerhuL}
schemes: [fp32, fp16, prune:0.05, prune:0.1, prune:0.1+fp16, int8]
compression: {calib_split: train, calib_samples: 64}
budgets: {gamma: 0.16, tau_ms: 200.0, size_mb: 50.0}
target: {backend: onnxruntime, threads: 2, runs: 100, warmup: 10}
eval: {protocol: nyu, batch_size: 4}
