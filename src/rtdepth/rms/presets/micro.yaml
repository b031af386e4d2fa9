# micro: the smallest complete search, a smoke test of the whole pipeline (seconds, not a real result):
# one candidate at 64x64, 3 synthetic outdoor sequences of 2 frames (train / val / test one each),
# 1 epoch of at most 2 steps, 2 recipes x 1 loss, 2 schemes. The budgets are wide on purpose.
name: micro
candidates:
  - {name: speed_050, options: {input_size: [64, 64], min_depth: 0.5, max_depth: 80.0}}
data:
  synthetic: {scene: outdoor, sequences: 3, frames: 2, size: 64x64, seed: 0}
training:
  epochs: 1
  batch_size: 2
  max_steps_per_epoch: 2
  optim: {name: adam, lr: 1.0e-3}
recipes: [ori, ori+flip]
losses:
  - {name: sig, label: SigL, options: {warm_iter: 1}}
schemes: [fp32, fp16]
compression: {calib_samples: 2}
budgets: {gamma: 20.0, tau_ms: 1000.0, size_mb: null}
target: {backend: torch, threads: 1, runs: 5, warmup: 1}
eval: {batch_size: 2}
