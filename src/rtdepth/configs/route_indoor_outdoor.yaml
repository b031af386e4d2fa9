# The shipped router `router_indoor_outdoor` (docs/ROUTING.md): PolicyNet over three shipped experts, trained
# with GRPO (MAV-SLAM §4.3) on rendered indoor rooms, outdoor streets, degraded frames and real 7-Scenes frames.
# Data: `python benchmarks/route_data.py` writes data/route/. Train: `rtdepth route train configs/route_indoor_outdoor.yaml`.
# Experts are asset names, so the router folder works from a fresh install; swap in other experts here (any
# N >= 2 model folders, run folders, ONNX files or asset names) and retrain.
experts:
  - {ref: speed_synth_indoor, name: indoor}
  - {ref: speed_050_synth_outdoor, name: outdoor}
  - {ref: speed_050_synth_robust, name: robust}
embedding: {kind: encoder, model: speed_050_synth_robust, image_stats: true}
policy: {hidden: [128], dropout: 0.0}
data:
  train:
    - {data: folder:data/route/train/indoor, domain: indoor}
    - {data: folder:data/route/train/outdoor, domain: outdoor}
    - {data: folder:data/route/train/degraded, domain: degraded}
    - {data: folder:data/route/train/real, domain: real}
grpo:
  epochs: 100
  grad_clip: null
  batch_size: 64
  samples_per_frame: 4
  inner_steps: 4
  lr: 3.0e-3
  weight_decay: 1.0e-4
  clip_eps: 0.2
  rank_rewards: [1.0, 0.5, 0.2]
  rank_by: gt_scaled
  scale_weight: 1.0
  scale_candidate: perturbed
  scale_noise: 0.05
  log_every: 10
seed: 0
out: runs/route_indoor_outdoor
