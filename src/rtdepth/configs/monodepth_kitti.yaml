# MonoDepth-style (ResNet-18) on KITTI (Eigen split) with the RMS paper's training set-up: 20 epochs,
# batch 4, SigLoss, and the best augmentation of its step 2, Ori+Flip+Mask+CutFlip, used as the paper
# does (each technique adds a full copy of the training set: augment_mode expand). Input 192x640 with
# Adam at 1e-4 and a x0.1 step at epoch 15, as Monodepth2. Garg crop, 1e-3-80 m.
model:
  name: monodepth
  options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}
data:
  kind: kitti
  root: data/kitti
  train_split: train
  val_split: test
  size: 640x192
  fit: resize
  augment: ori+flip+mask+cutflip
  augment_mode: expand
loss: {name: sig}
optim: {name: adam, lr: 1.0e-4, amsgrad: false}
sched: {name: step, step_epochs: 15, gamma: 0.1}
train: {epochs: 20, batch_size: 4, num_workers: 8, seed: 0, best_metric: abs_rel, log_every: 100}
eval: {protocol: kitti_eigen, batch_size: 4}
out: runs/monodepth_kitti
