# A router over the real-trained and the synthetic experts, trained on tables with real frames and choosing
# conservatively (docs/ROUTING.md, "Routers with real-trained experts"; issue 27 §4):
# - tables: rendered rooms / streets / degraded renders (their first 6 of 8 sequences; the last ones validate),
#   TUM fr3/cabinet (58 key frames: a camera and scene no expert trained on) and 7-Scenes frames 0-299 (every 5th;
#   speed_real_indoor's own training frames);
# - experts ranked by the abs_rel of their prediction as it is (grpo.rank_by: abs_rel, the real-frame goal's metric);
# - a default expert (the best mean rank reward over the training frames) that the policy's argmax replaces only
#   with a log-probability margin, chosen on the validation frames (rendered hold-outs + the RealSense office
#   sweep, validation only);
# - the scale head only for experts without a focal input (canonical-camera experts are metric from the focal).
# Data: `python benchmarks/route_data.py`. Train: `rtdepth route train configs/route_real_prior.yaml`.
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
    - {data: tum:../shared/data/real/tum_fr3_cabinet_keyframes, domain: real TUM fr3}
    - {data: 7scenes:../shared/data/real/7scenes_400, split: ":0:300", every: 5, domain: real 7-Scenes,
       options: {register: true}}
  val:
    - {data: folder:data/route/train/indoor, domain: indoor, start: 60}
    - {data: folder:data/route/train/outdoor, domain: outdoor, start: 60}
    - {data: folder:data/route/train/degraded, domain: degraded, start: 30, limit: 10}
    - {data: folder:data/route/train/degraded, domain: degraded, start: 70}
    - {data: tum:../shared/data/real/realsense_office_val, domain: real RealSense,
       options: {associations: associations.txt, depth_scale: 1000.0}}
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
  rank_by: abs_rel
  scale_weight: 1.0
  scale_candidate: perturbed
  scale_noise: 0.05
  cost_weight: 0.0
  log_every: 10
router:
  default_expert: auto
  margin: [0.0, 0.5, 1.0, 2.0, 4.0, 8.0]
  scale: without_focal
seed: 0
out: runs/route_real_prior
