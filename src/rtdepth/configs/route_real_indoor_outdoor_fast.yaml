# A router over real-trained and synthetic experts (issue: routers with real experts; docs/ROUTING.md):
# as configs/route_indoor_outdoor_fast.yaml (cost-aware ranking) with the two real-trained experts added:
# speed_real_indoor (SPEED fine-tuned on 7-Scenes, canonical camera) and fastdepth_nyu_metric (the NYU-trained
# FastDepth, canonical camera). Every expert gets each frame's focal length (the predict contract).
# Data: `python benchmarks/route_data.py`. Train: `rtdepth route train configs/route_real_indoor_outdoor_fast.yaml`.
experts:
  - {ref: speed_synth_indoor, name: indoor}
  - {ref: speed_050_synth_outdoor, name: outdoor}
  - {ref: speed_050_synth_robust, name: robust}
  - {ref: speed_real_indoor, name: real_indoor}
  - {ref: fastdepth_nyu_metric, name: nyu}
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
  cost_weight: 1.0
  log_every: 10
seed: 0
out: runs/route_real_indoor_outdoor_fast
