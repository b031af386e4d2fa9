# quick: the whole three-step search on a tiny synthetic outdoor set, a few minutes on 2 CPU cores (the demo).
# Three real-time candidates at 96x128 (speed_96x128, speed_050, fastdepth), 5 synthetic street sequences of
# 6 frames at 128x96 (3 train, 1 val, 1 test), 4 epochs of at most 12 steps (batch 4, Adam 5e-3), 3 recipes x
# 2 losses, 4 schemes. gamma = 0.65 is 0.8 x the REL of the constant baseline on this preset's validation
# split (the training set's median depth, 9.5 m, everywhere: REL 0.82; tests/test_rms_quick_gamma.py checks
# it), so a candidate passes only if it learned something beyond the scene's depth scale; tau 50 ms and
# 20 MB are real. As in the paper's expand mode, a recipe with more techniques adds copies of the training
# set, so it trains more steps per epoch (up to the cap): Ori. alone has 18 frames, 4 steps an epoch.
name: quick
candidates:
  - {name: speed_96x128, options: {min_depth: 0.5, max_depth: 80.0}}
  - {name: speed_050, options: {input_size: [96, 128], min_depth: 0.5, max_depth: 80.0}}
  - {name: fastdepth, options: {input_size: [96, 128], min_depth: 0.5, max_depth: 80.0}}
data:
  synthetic: {scene: outdoor, sequences: 5, frames: 6, size: 128x96, seed: 0}
training:
  epochs: 4
  batch_size: 4
  max_steps_per_epoch: 12
  optim: {name: adam, lr: 5.0e-3}
recipes: [ori, ori+flip, ori+flip+mask+cutflip]
losses:
  - {name: sig, label: SigL, options: {warm_iter: 4}}
  - {name: berhu, label: BerhuL}
schemes: [fp32, fp16, prune:0.1, int8]
compression: {calib_samples: 8}
budgets: {gamma: 0.65, tau_ms: 50.0, size_mb: 20.0}
target: {backend: torch, threads: 1, runs: 20, warmup: 3}
eval: {batch_size: 4}
