# synth_outdoor: a complete search on the embedded synthetic street scenes, sized for 20-30 minutes on
# 2 CPU cores with the process executor (2 workers x 1 thread). Four real-time candidates at 96x128,
# 20 rendered sequences of 10 frames at 128x96 (17 train, 1 val, 2 test), 10 epochs of at most 30 steps
# (batch 8, Adam 3e-3), 6 recipes (Table 3's best-performing families) x SigLoss / BerHu, 9 schemes with
# pruning fine-tuned for one epoch. The budgets are those of a small outdoor robot running the model on one
# CPU thread next to its other work: REL <= 0.15 (300 steps bring speed_050 and speed_96x128 to about 0.13 on
# these scenes; not a KITTI figure), 25 ms (40 fps), 5 MB.
name: synth_outdoor
candidates:
  - {name: speed_96x128, options: {min_depth: 0.5, max_depth: 80.0}}
  - {name: speed_050, options: {input_size: [96, 128], min_depth: 0.5, max_depth: 80.0}}
  - {name: fastdepth, options: {input_size: [96, 128], min_depth: 0.5, max_depth: 80.0}}
  - {name: monodepth, options: {input_size: [96, 128], min_depth: 0.5, max_depth: 80.0}}
data:
  synthetic: {scene: outdoor, sequences: 20, frames: 10, size: 128x96, seed: 0}
training:
  epochs: 10
  batch_size: 8
  max_steps_per_epoch: 30
  optim: {name: adam, lr: 3.0e-3}
recipes:
  - ori
  - ori+flip
  - ori+mask
  - ori+flip+mask
  - ori+flip+mask+cutflip
  - ori+mask+mask_scale+cutflip
losses:
  - {name: sig, label: SigL, options: {warm_iter: 20}}
  - {name: berhu, label: BerhuL}
schemes: [fp32, fp16, prune:0.1, prune:0.3, prune:0.1+fp16, int8, ov_int8, ov_bf16, sprune:0.25]
compression:
  calib_samples: 32
  finetune: {epochs: 1, lr: 1.0e-4, batch_size: 8, loss: sig}
budgets: {gamma: 0.15, tau_ms: 25.0, size_mb: 5.0}
# every scheme's latency on the one runtime that would deploy it (OpenVINO: the fastest on x86 CPUs here)
target: {backend: openvino, threads: 1, runs: 50, warmup: 5}
eval: {batch_size: 8}
executor: {kind: process, workers: 2, threads: 1}
