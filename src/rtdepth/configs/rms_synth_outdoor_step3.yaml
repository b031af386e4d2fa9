# The synth_outdoor search (src/rtdepth/rms/presets/synth_outdoor.yaml) narrowed to the base model and recipe
# its full run chose (docs/RMS.md, steps 1-2: speed_050, ori+mask+mask_scale+cutflip with SigLoss), so that
# step 3 — every compression scheme measured on the one runtime that would deploy it (OpenVINO) — reruns in
# about half an hour on 2 shared CPU cores:
#   rtdepth rms configs/rms_synth_outdoor_step3.yaml --out runs/rms_synth_outdoor_step3
name: synth_outdoor_step3
candidates:
  - {name: speed_050, options: {input_size: [96, 128], min_depth: 0.5, max_depth: 80.0}}
data:
  synthetic: {scene: outdoor, sequences: 20, frames: 10, size: 128x96, seed: 0}
training:
  epochs: 10
  batch_size: 8
  max_steps_per_epoch: 30
  optim: {name: adam, lr: 3.0e-3}
recipes:
  - ori+mask+mask_scale+cutflip
losses:
  - {name: sig, label: SigL, options: {warm_iter: 20}}
schemes: [fp32, fp16, prune:0.1, prune:0.3, prune:0.1+fp16, int8, ov_int8, ov_bf16, sprune:0.25]
compression:
  calib_samples: 32
  finetune: {epochs: 1, lr: 1.0e-4, batch_size: 8, loss: sig}
budgets: {gamma: 0.15, tau_ms: 25.0, size_mb: 5.0}
target: {backend: openvino, threads: 1, runs: 50, warmup: 5}
eval: {batch_size: 8}
executor: {kind: local}
