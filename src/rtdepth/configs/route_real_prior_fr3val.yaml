# configs/route_real_prior.yaml with another validation set (docs/ROUTING.md, "Routers with real-trained experts"):
# the RealSense sweep's intrinsics are unknown (its SOURCE.md), so canonical-camera experts were scored there at an
# assumed focal length; here the real validation frames are the last 19 of the 58 TUM fr3/cabinet key frames (a
# known camera no expert trained on) and the first 39 stay in the tables, with the rendered hold-outs as before.
# This change was made after route_real_prior's test figures had been seen. On these validation frames
# benchmarks/route_select.py picks the paper's ranking (grpo.rank_by: gt_scaled) with all tables; the default
# expert's margin and the scale mode (router.scale: a list) are chosen on them by the trainer.
# Data: `python benchmarks/route_data.py`. Train: `rtdepth route train configs/route_real_prior_fr3val.yaml`.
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
    - {data: folder:data/route/train/indoor, domain: indoor, limit: 60}
    - {data: folder:data/route/train/outdoor, domain: outdoor, limit: 60}
    - {data: folder:data/route/train/degraded, domain: degraded, limit: 30}
    - {data: folder:data/route/train/degraded, domain: degraded, start: 40, limit: 30}
    - {data: tum:../shared/data/real/tum_fr3_cabinet_keyframes, domain: real TUM fr3, limit: 39}
    - {data: 7scenes:../shared/data/real/7scenes_400, split: ":0:300", every: 5, domain: real 7-Scenes,
       options: {register: true}}
  val:
    - {data: folder:data/route/train/indoor, domain: indoor, start: 60}
    - {data: folder:data/route/train/outdoor, domain: outdoor, start: 60}
    - {data: folder:data/route/train/degraded, domain: degraded, start: 30, limit: 10}
    - {data: folder:data/route/train/degraded, domain: degraded, start: 70}
    - {data: tum:../shared/data/real/tum_fr3_cabinet_keyframes, domain: real TUM fr3, start: 39}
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
  cost_weight: 0.0
  log_every: 10
router:
  default_expert: auto
  margin: [0.0, 0.5, 1.0, 2.0, 4.0, 8.0]
  scale: [none, without_focal, all]
seed: 0
out: runs/route_real_prior_fr3val
