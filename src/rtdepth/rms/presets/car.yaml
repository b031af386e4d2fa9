# car: an autonomous car (RMS paper §5.1, §6): high speed, so accuracy and latency are both strict.
# The paper's budgets: gamma = 0.05 (REL) and tau = 100 ms; a 600 MB size cap holds the paper's FP16
# IEBins (0.54 GB, Table 7). KITTI Eigen split (data/kitti; override data.root), Garg crop, 1e-3-80 m,
# 192x640 inputs; the paper's training set-up (20 epochs, batch 4, recipes of Table 3 in expand mode,
# SigLoss and BerHu) and the schemes of Table 5 plus INT8 and structured pruning.
# Latency: ONNX Runtime, 4 threads (set target.provider=cuda on a GPU car computer).
name: car
candidates:
  - {name: monodepth, options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}}
  - {name: speed, options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}}
  - {name: fastdepth, options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}}
  - {name: emtnet, options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}}
data:
  kind: kitti
  root: data/kitti
  train_split: train
  val_split: test
  size: 640x192
training:
  epochs: 20
  batch_size: 4
  num_workers: 4
  optim: {name: adam, lr: 1.0e-4, amsgrad: false}
  sched: {name: step, step_epochs: 15, gamma: 0.1}
recipes:
  - ori
  - ori+flip
  - ori+scale
  - ori+noise
  - ori+brightness
  - ori+rotate
  - ori+mask
  - ori+mask_scale
  - ori+noise+brightness
  - ori+scale+brightness
  - ori+flip+noise
  - ori+flip+mask
  - ori+flip+mask+cutflip
  - ori+flip+mask+rotate+cutflip
  - ori+scale+rotate+translate+noise+flip
  - ori+mask+mask_scale+cutflip
  - ori+scale+rotate+translate+noise+flip+mask+mask_scale+cutflip
losses:
  - {name: sig, label: SigL}
  - {name: berhu, label: BerhuL}
schemes: [fp32, fp16, prune:0.05, prune:0.1, prune:0.15, prune:0.1+fp16, int8, sprune:0.1]
compression: {calib_split: train, calib_samples: 64}
budgets: {gamma: 0.05, tau_ms: 100.0, size_mb: 600.0}
target: {backend: onnxruntime, threads: 4, runs: 100, warmup: 10}
eval: {protocol: kitti_eigen, batch_size: 4}
