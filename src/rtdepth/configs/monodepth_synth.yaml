# MonoDepth-style ResNet-18 encoder-decoder on the embedded synthetic outdoor streets (0-80 m), at 96x320
# so that it trains on a CPU. Recipe of the RMS paper's step 2 winner: SigLoss and Ori+Flip+Mask+CutFlip;
# Adam at 1e-4 as Monodepth2.
model:
  name: monodepth
  options: {input_size: [96, 320], min_depth: 0.001, max_depth: 80.0}
data:
  kind: folder
  root: data/synth_outdoor
  train_split: train
  val_split: val
  size: 320x96
  fit: resize
  augment: ori+flip+mask+cutflip
  augment_mode: random
  synthetic: {scene: outdoor, sequences: 6, frames: 16, size: 320x96, seed: 0}
loss: {name: sig}
optim: {name: adam, lr: 1.0e-4, amsgrad: false}
sched: {name: step, step_epochs: 6, gamma: 0.1}
train: {epochs: 8, batch_size: 8, num_workers: 2, seed: 0, best_metric: abs_rel, log_every: 5}
eval: {protocol: none}
out: runs/monodepth_synth
