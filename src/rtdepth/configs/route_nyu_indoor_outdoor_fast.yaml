# A router over the NYU-trained FastDepth (canonical camera) and the synthetic experts (docs/ROUTING.md, "Routers
# with real-trained experts"): as configs/route_real_indoor_outdoor_fast.yaml without speed_real_indoor, whose
# training scene (7-Scenes) is the policy's only real training data. Measured with grpo.rank_by=raw
# grpo.cost_weight=0. Data: `python benchmarks/route_data.py`.
# Train: `rtdepth route train configs/route_nyu_indoor_outdoor_fast.yaml grpo.rank_by=raw grpo.cost_weight=0`.
experts:
  - {ref: speed_synth_indoor, name: indoor}
  - {ref: speed_050_synth_outdoor, name: outdoor}
  - {ref: speed_050_synth_robust, name: robust}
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
out: runs/route_nyu_indoor_outdoor_fast
