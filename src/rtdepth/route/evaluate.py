"""The router against its experts on a labelled mixed test set (the comparison of MAV-SLAM Table 3).

Methods, every one on every frame (metrics per image by :class:`rtdepth.metrics.MetricAccumulator`, protocol
``none`` with each source's own depth range, as ``rtdepth eval``; then the mean over images):

* each single expert ``D_k`` as it predicts;
* ``routed, no scale``: the policy's expert, ``D_a``;
* ``routed``: ``ŝ_a · D_a`` (clamped to the router's range) — what the router returns;
* ``oracle``: per frame the expert with the lowest RMSE after its GT scale (Eq. 2), with that scale — it needs
  the ground truth, an upper bound for routing and scale;
* ``run all, mean``: the mean of all experts' predictions (no scale);
* ``oracle, abs_rel``: per frame the expert whose raw prediction has the lowest abs_rel, as predicted (the bound
  of routing without scale, judged by the metric the real-frame goal uses; needs the ground truth);
* ``flat at median``: every pixel at the frame's own ground-truth median (a constant-depth floor; needs GT).

The router's choice is :meth:`Router.choose` (its default expert and margin, if any) and its scale
:meth:`Router.expert_scales` (only the experts of ``scale_experts``).

Time per frame (median over frames, batch 1, one process, interleaved on each frame): each expert alone; the
router end to end (``router(x)``: embedding + policy + the chosen expert) measured by calling it; the policy
MLP alone; the embedding alone; ``run all`` = the sum of the experts' times on that frame. Frames arrive resized
to the router's input size as ``rtdepth eval`` feeds them.
"""

from __future__ import annotations

import statistics
import time
from collections import defaultdict
from typing import Any, Sequence

import torch

from ..metrics import MetricAccumulator
from ..models import resize_depth, resize_image
from .cache import count_frames, iter_sources, sample_focals, valid_pixels
from .grpo import lstsq_scale, rmse
from .router import Router

ROUTED, NO_SCALE, ORACLE, MEAN = "routed", "routed, no scale", "oracle", "run all, mean"
ORACLE_ABS_REL, FLAT = "oracle, abs_rel", "flat at median"


def _ms(fn: Any) -> tuple[Any, float]:
    t = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t) * 1e3


@torch.no_grad()
def compare(router: Router, sources: Sequence[Any], progress: bool = True) -> dict[str, Any]:
    """Table-3 figures of ``router`` on ``sources`` (``SourceConfig``-like: data, split, domain, every, limit)."""
    from ..engine.progress import make_progress

    experts = router.expert_list
    methods = [e.name for e in experts] + [NO_SCALE, ROUTED, ORACLE, MEAN, ORACLE_ABS_REL, FLAT]
    accs: dict[tuple[str, str], MetricAccumulator] = {}
    times: dict[str, list[float]] = defaultdict(list)
    choice: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    oracle_choice: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    scales: dict[str, list[float]] = defaultdict(list)
    domains: list[str] = []
    router.eval()
    with make_progress(progress) as bar:
        task = bar.add_task("route eval", total=count_frames(sources))
        for domain, s in iter_sources(sources):
            meta = s.get("meta", {})
            gt = s["depth"].float()
            valid = valid_pixels(gt, meta)
            if not bool(valid.any()):
                bar.advance(task)
                continue
            if domain not in domains:
                domains.append(domain)
            x = resize_image(s["image"][None].float(), router.input_size)
            size = tuple(gt.shape[-2:])
            focal = sample_focals([s], router.input_size[1])
            preds, total = [], 0.0
            for e in experts:
                p, ms = _ms(lambda e=e: e(x, focal))
                times[e.name].append(ms)
                total += ms
                preds.append(resize_depth(resize_depth(p, router.input_size), size)[0])
            times[MEAN].append(total)
            emb, t_emb = _ms(lambda: router.embedder(x))
            (logits, sc), t_pol = _ms(lambda: router.policy(emb))
            times["embedding"].append(t_emb)
            times["policy"].append(t_pol)
            _, t_route = _ms(lambda: router(x, focal))
            times[ROUTED].append(t_route)
            a = int(router.choose(logits)[0])
            scale = float(router.expert_scales(sc)[0, a])
            choice[domain][experts[a].name] += 1
            scales[f"{domain}/{experts[a].name}"].append(scale)
            times[NO_SCALE].append(t_route)
            stack = torch.stack(preds)  # [N,1,H,W]
            m = valid.expand_as(stack)
            g = gt.expand_as(stack)
            s_gt = lstsq_scale(stack, g, m)
            err = rmse(stack * s_gt.view(-1, 1, 1, 1), g, m)
            k = int(torch.nan_to_num(err, nan=float("inf")).argmin())
            oracle_choice[domain][experts[k].name] += 1
            outs = {e.name: preds[i] for i, e in enumerate(experts)}
            outs[NO_SCALE] = preds[a].clamp(router.min_depth, router.max_depth)
            outs[ROUTED] = (scale * preds[a]).clamp(router.min_depth, router.max_depth)
            outs[ORACLE] = float(s_gt[k]) * preds[k]
            outs[MEAN] = stack.mean(0)
            g_valid = gt[valid]
            rel = torch.stack([((p[valid] - g_valid).abs() / g_valid).mean() for p in preds])
            outs[ORACLE_ABS_REL] = preds[int(torch.nan_to_num(rel, nan=float("inf")).argmin())]
            outs[FLAT] = torch.full_like(gt, float(g_valid.median()))
            name = str(meta.get("name", "frame"))
            for method, pred in outs.items():
                key = (method, domain)
                if key not in accs:
                    accs[key] = MetricAccumulator("none", min_depth=max(float(meta.get("min_depth", 1e-3)), 1e-3),
                                                  max_depth=float(meta.get("max_depth", 80.0)))
                accs[key].update(pred[None], gt[None], name=name)
            bar.advance(task)
    if not domains:
        raise ValueError("route eval: no frame with valid ground truth in the sources")

    def summary(rows: list[dict[str, Any]]) -> dict[str, float]:
        ok = [r for r in rows if r["rmse"] == r["rmse"]]
        return {"rmse": sum(r["rmse"] for r in ok) / len(ok), "abs_rel": sum(r["abs_rel"] for r in ok) / len(ok),
                "d1": sum(r["d1"] for r in ok) / len(ok), "frames": len(ok)}

    table: dict[str, Any] = {}
    for method in methods:
        per_domain = {d: summary(accs[(method, d)].per_image) for d in domains}
        rows = [r for d in domains for r in accs[(method, d)].per_image]
        table[method] = {"all": summary(rows), "domains": per_domain}
    med = {k: statistics.median(v) for k, v in times.items()}
    for method in methods:
        table[method]["time_ms"] = med.get(method)
    for method in (ORACLE, ORACLE_ABS_REL, FLAT):
        table[method]["time_ms"] = None  # needs the ground truth
    expert_times = [med[e.name] for e in experts]
    return {
        "experts": [e.name for e in experts], "domains": domains, "methods": methods, "table": table,
        "time_ms": med, "mean_expert_time_ms": sum(expert_times) / len(expert_times),
        "choices": {d: dict(choice[d]) for d in domains}, "oracle_choices": {d: dict(oracle_choice[d]) for d in domains},
        "scales": {k: {"median": statistics.median(v), "n": len(v)} for k, v in scales.items()},
        "frames": sum(table[ROUTED]["domains"][d]["frames"] for d in domains),
        "threads": torch.get_num_threads(),
    }
