"""GRPO training of the router's PolicyNet over cached expert statistics (MAV-SLAM §4.3, Eqs. 2–8).

One epoch visits every training frame once, in batches of B frames (seeded permutation). Per batch:

1. rollout with π_old (the current weights, no gradient): logits and scales s_current; G actions sampled per
   frame from the categorical π_old(·|s) (``samples_per_frame``);
2. rewards: each sampled expert's rank reward on its frame (1.0 / 0.5 / 0.2, …; ranked by GT-scaled or raw
   RMSE, ``rank_by``), normalised over all B·G samples (Eq. 3) into advantages (Eq. 5);
3. ``inner_steps`` Adam updates of π_new on ``L_total = L_policy (Eq. 6, ratio Eq. 4) + w · 1/N Σ_i L_scale^(i)``
   (Eqs. 7–8; every expert's scale against its Eq. 2 scale on every frame of the batch).

Logged per epoch (``log.csv``): the mean raw reward of the sampled actions, the policy and scale losses, the
greedy policy's agreement with the oracle expert, and (with validation sources) the greedy routed RMSE with
the predicted scale. ``checkpoint.pt`` after every epoch (weights, optimiser, generator, log) makes ``--resume``
continue exactly; the router is written to ``OUT/model/`` (best validation RMSE, else the last epoch).
"""

from __future__ import annotations

import csv
import io
import math
import time
from pathlib import Path
from typing import Any, Callable

import torch

from ..utils import atomic_path, load_torch_file, write_bytes_atomic, write_json_atomic
from .cache import FrameCache, build_cache, load_or_build
from .config import GRPOConfig, RouteConfig, route_config_dict, save_route_config
from .embed import build_embedder
from .experts import load_expert
from .grpo import normalize_rewards, policy_loss, probability_ratio, rank_rewards, scale_loss, total_loss
from .policy import PolicyNet, choose_with_default
from .router import Router

LOG_FIELDS = ("epoch", "reward", "policy_loss", "scale_loss", "total_loss", "agree", "val_rmse", "val_agree",
              "time_s")


def frame_rewards(cache: FrameCache, cfg: GRPOConfig, scales: torch.Tensor | None = None) -> torch.Tensor:
    """Rank rewards ``[M, N]`` of every expert on every cached frame, ranked by the RMSE of ``s·D_k`` with s the
    GT scale (``rank_by = gt_scaled``), 1 (``raw``), or the policy's own predicted scale (``policy_scaled``:
    ``scales [M, N]``, required), or by the abs_rel of ``D_k`` as predicted (``abs_rel``)."""
    if cfg.rank_by == "gt_scaled":
        err = cache.rmse_scaled
    elif cfg.rank_by == "abs_rel":
        if cache.abs_rel is None:
            raise ValueError("grpo.rank_by abs_rel needs per-frame abs_rel in the cache (rebuild it: delete the cache)")
        err = torch.nan_to_num(cache.abs_rel, nan=float("inf"))
    elif cfg.rank_by == "raw":
        err = cache.rmse_raw
    else:
        if scales is None:
            raise ValueError("rank_by policy_scaled needs the policy's scales")
        err = cache.rmse_at(scales.detach().double())
    if cfg.cost_weight > 0:  # not in the paper: an expert c times as slow as the slowest counts (1 + λc)·RMSE
        if cache.costs is None:
            raise ValueError("grpo.cost_weight needs expert times in the cache (rebuild it: delete the cache file)")
        c = torch.tensor(cache.costs, dtype=err.dtype)
        err = err * (1 + cfg.cost_weight * c / c.max())
    return rank_rewards(err.float(), cfg.rank_rewards)


@torch.no_grad()
def greedy_metrics(policy: PolicyNet, cache: FrameCache, cfg: GRPOConfig) -> dict[str, float]:
    """The greedy policy on ``cache``: agreement with the best-ranked expert, and the mean per-frame RMSE of
    ``ŝ_a · D_a`` (closed form from the cached statistics)."""
    was = policy.training
    policy.eval()
    logits, scales = policy(cache.emb)
    policy.train(was)
    a = logits.argmax(1)
    best = frame_rewards(cache, cfg, scales).argmax(1)
    rm = cache.rmse_at(scales.double()).gather(1, a[:, None]).squeeze(1)
    return {"agree": float((a == best).float().mean()), "rmse": float(rm.mean())}


def grpo_epoch(policy: PolicyNet, opt: torch.optim.Optimizer, cache: FrameCache, rewards: torch.Tensor | None,
               cfg: GRPOConfig, gen: torch.Generator) -> dict[str, float]:
    """One epoch of GRPO over ``cache`` (module docstring); returns the epoch's mean figures."""
    policy.train()
    M = len(cache)
    gt_scale = cache.gt_scale.float()
    emb = cache.emb.float()
    perm = torch.randperm(M, generator=gen)
    sums = {"reward": 0.0, "policy_loss": 0.0, "scale_loss": 0.0, "total_loss": 0.0}
    batches = 0
    for start in range(0, M, cfg.batch_size):
        idx = perm[start:start + cfg.batch_size]
        if len(idx) < 2:
            continue
        e, sg = emb[idx], gt_scale[idx]
        with torch.no_grad():  # rollout with π_old
            logits_old, s_current = policy(e)
            rf = rewards[idx] if rewards is not None else frame_rewards(cache.subset(idx), cfg, s_current)
            probs = torch.softmax(logits_old, 1)
            actions = torch.multinomial(probs, cfg.samples_per_frame, replacement=True, generator=gen)  # [B, G]
            raw = rf.gather(1, actions)
            adv = normalize_rewards(raw)  # Eq. 3 over all B·G samples; A = R̂ (Eq. 5)
            logp_old = torch.log_softmax(logits_old, 1).gather(1, actions)
            noise = torch.randn(s_current.shape, generator=gen) if cfg.scale_candidate == "perturbed" else None
        for _ in range(cfg.inner_steps):
            logits, s_new = policy(e)
            logp = torch.log_softmax(logits, 1).gather(1, actions)
            lp = policy_loss(probability_ratio(logp, logp_old), adv, cfg.clip_eps)
            if cfg.scale_candidate == "rollout":  # s_current: π_old's scale, s_new: π_new's
                ls = scale_loss(s_current, s_new, sg).mean(0)  # [N]: L_scale^(i), mean over frames
            else:  # s_current: π_new's scale, s_new: a log-normal perturbation of it (both differentiable)
                cand = s_new * torch.exp(cfg.scale_noise * noise)
                ls = scale_loss(s_new, cand, sg).mean(0)
            loss = total_loss(lp, cfg.scale_weight * ls)
            if cfg.entropy_coef > 0:  # not in the paper: keeps π from collapsing onto one expert too early
                loss = loss - cfg.entropy_coef * torch.distributions.Categorical(logits=logits).entropy().mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip is not None:
                torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.grad_clip)
            opt.step()
        sums["reward"] += float(raw.mean())
        sums["policy_loss"] += float(lp.detach())
        sums["scale_loss"] += float(ls.detach().mean())
        sums["total_loss"] += float(loss.detach())
        batches += 1
    return {k: v / max(batches, 1) for k, v in sums.items()}


def make_optimizer(policy: PolicyNet, cfg: GRPOConfig) -> torch.optim.Optimizer:
    return torch.optim.AdamW(policy.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)


def train_policy(policy: PolicyNet, train: FrameCache, cfg: GRPOConfig, seed: int = 0,
                 val: FrameCache | None = None, state: dict[str, Any] | None = None,
                 on_epoch: Callable[[dict[str, Any], dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """GRPO over ``train`` for ``cfg.epochs`` epochs (continuing from a checkpoint ``state``); returns
    ``{"log": [...], "best": {...}, "best_state": policy state}``. ``on_epoch(row, state)`` sees each epoch."""
    opt = make_optimizer(policy, cfg)
    gen = torch.Generator().manual_seed(int(seed))
    log: list[dict[str, Any]] = []
    best: dict[str, Any] = {"epoch": None, "val_rmse": math.inf}
    best_state = {k: v.clone() for k, v in policy.state_dict().items()}
    start = 0
    if state is not None:
        policy.load_state_dict(state["policy"])
        opt.load_state_dict(state["optimizer"])
        gen.set_state(state["generator"])
        log, best, start = list(state["log"]), dict(state["best"]), int(state["epoch"])
        best_state = state["best_state"]
    rewards = None if cfg.rank_by == "policy_scaled" else frame_rewards(train, cfg)  # else per rollout
    for epoch in range(start + 1, cfg.epochs + 1):
        t0 = time.perf_counter()
        row: dict[str, Any] = {"epoch": epoch, **grpo_epoch(policy, opt, train, rewards, cfg, gen)}
        row["agree"] = greedy_metrics(policy, train, cfg)["agree"]
        if val is not None and len(val):
            gm = greedy_metrics(policy, val, cfg)
            row["val_rmse"], row["val_agree"] = gm["rmse"], gm["agree"]
            if gm["rmse"] < best["val_rmse"]:
                best = {"epoch": epoch, "val_rmse": gm["rmse"], "val_agree": gm["agree"]}
                best_state = {k: v.clone() for k, v in policy.state_dict().items()}
        else:
            row["val_rmse"] = row["val_agree"] = None
            best = {"epoch": epoch, "val_rmse": None}
            best_state = {k: v.clone() for k, v in policy.state_dict().items()}
        row["time_s"] = time.perf_counter() - t0
        log.append(row)
        state = {"policy": policy.state_dict(), "optimizer": opt.state_dict(), "generator": gen.get_state(),
                 "log": log, "best": best, "best_state": best_state, "epoch": epoch}
        if on_epoch is not None:
            on_epoch(row, state)
    return {"log": log, "best": best, "best_state": best_state}


def _write_log(path: Path, log: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, LOG_FIELDS, extrasaction="ignore")
    w.writeheader()
    for r in log:
        w.writerow({k: (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r.get(k, "")) for k in LOG_FIELDS})
    write_bytes_atomic(path, buf.getvalue().encode())


def cache_key(cfg: RouteConfig, sources: Any, input_size: tuple[int, int]) -> dict[str, Any]:
    d = route_config_dict(cfg)
    # "camera": 2 since the experts get each sample's focal length (the predict contract); caches of 1 did not.
    # "resize": "antialias" since network inputs are shrunk with antialiasing (models.predict.resize_image);
    # caches without the key fed aliased inputs and are rebuilt
    return {"experts": d["experts"], "embedding": d["embedding"], "sources": [s.model_dump(mode="json") for s in sources],
            "input_size": list(input_size), "camera": 2, "resize": "antialias"}


def default_expert_index(train: FrameCache, cfg: GRPOConfig) -> int:
    """The expert with the best mean rank reward over the training frames (ties: the first)."""
    return int(frame_rewards(train, cfg).double().mean(0).argmax())


def scale_mask(mode: str, uses_focal: list[bool]) -> list[bool]:
    """Which experts' predicted scale is applied: ``all``, ``none``, or ``without_focal`` (experts whose metric
    scale does not come from a focal-length input)."""
    return [mode == "all" or (mode == "without_focal" and not f) for f in uses_focal]


@torch.no_grad()
def select_scale(policy: PolicyNet, val: FrameCache | None, choices: torch.Tensor | None, modes: list[str],
                 uses_focal: list[bool]) -> tuple[str, list[dict[str, Any]]]:
    """The scale mode of ``modes`` with the lowest RMSE of ``ŝ·D`` (closed form, :meth:`FrameCache.rmse_at`) of
    the chosen experts ``choices [M]`` on ``val``, each domain weighing the same (ties: the first listed);
    without validation frames, the first mode. Returns (mode, [{scale, val_rmse}, ...])."""
    if val is None or not len(val) or len(modes) == 1 or choices is None:
        return modes[0], []
    was = policy.training
    policy.eval()
    scales = policy(val.emb.float())[1].double()
    policy.train(was)
    rows = []
    for mode in modes:
        keep = torch.tensor(scale_mask(mode, uses_focal))[None]
        rm = val.rmse_at(torch.where(keep, scales, torch.ones_like(scales))).gather(1, choices[:, None]).squeeze(1)
        rows.append({"scale": mode, "val_rmse": domain_mean(rm, val.domains)})
    return min(rows, key=lambda r: r["val_rmse"])["scale"], rows


def domain_mean(values: torch.Tensor, domains: list[str]) -> float:
    """The mean over domains of each domain's mean of ``values [M]`` (every domain weighs the same)."""
    groups = [[i for i, d in enumerate(domains) if d == dom] for dom in dict.fromkeys(domains)]
    return float(sum(values[g].double().mean() for g in groups) / len(groups))


@torch.no_grad()
def choice_abs_rel(policy: PolicyNet, cache: FrameCache, default: int | None = None, margin: float = 0.0
                   ) -> tuple[float, torch.Tensor]:
    """``(domain-balanced mean abs_rel, choices [M])`` of the raw predictions the greedy policy picks on ``cache``
    (with ``default``/``margin`` as :func:`choose_with_default`)."""
    if cache.abs_rel is None:
        raise ValueError("abs_rel of the chosen experts needs abs_rel in the cache (rebuild it)")
    was = policy.training
    policy.eval()
    logits, _ = policy(cache.emb.float())
    policy.train(was)
    a = choose_with_default(logits, default, margin)
    rel = torch.nan_to_num(cache.abs_rel, nan=0.0).gather(1, a[:, None]).squeeze(1)
    return domain_mean(rel, cache.domains), a


@torch.no_grad()
def select_margin(policy: PolicyNet, val: FrameCache | None, default: int, margins: list[float]
                  ) -> tuple[float, list[dict[str, float]]]:
    """The margin of ``margins`` whose choices (:func:`choose_with_default`) have the lowest mean abs_rel of the
    raw prediction on ``val`` (each validation domain weighing the same, :func:`domain_mean`; ties: the first
    listed); without validation frames, the first margin. Returns (margin, [{margin, val_abs_rel,
    default_share}, ...])."""
    if val is None or not len(val) or len(margins) == 1:
        return float(margins[0]), []
    rows = []
    for m in margins:
        score, a = choice_abs_rel(policy, val, default, float(m))
        rows.append({"margin": float(m), "val_abs_rel": score, "default_share": float((a == default).double().mean())})
    best = min(rows, key=lambda r: r["val_abs_rel"])  # min keeps the first of equal values
    return best["margin"], rows


def train_router(cfg: RouteConfig, resume: bool = False, progress: bool = True,
                 echo: Callable[[str], None] | None = None) -> dict[str, Any]:
    """``rtdepth route train``: build (or reuse) the caches, run GRPO, write the run folder; returns a summary."""
    say = echo or (lambda _m: None)
    out = Path(cfg.out)
    ckpt = out / "checkpoint.pt"
    if resume and not ckpt.is_file():
        raise FileNotFoundError(f"{ckpt}: nothing to resume (no checkpoint in {out})")
    if not resume and ckpt.is_file():
        raise FileExistsError(f"{out}: holds a run already (checkpoint.pt); pass --resume, or choose another out")
    resume_state = load_torch_file(ckpt, "route checkpoint") if resume else None  # before the slow cache
    out.mkdir(parents=True, exist_ok=True)
    save_route_config(cfg, out / "config.yaml")
    torch.manual_seed(cfg.seed)
    experts = [load_expert(e.ref, e.name) for e in cfg.experts]
    names = [e.name for e in experts]
    if len(set(names)) != len(names):
        raise ValueError(f"experts: names must be unique, got {names} (give each a 'name')")
    if cfg.router.default_expert not in (None, "auto", *names):
        raise ValueError(f"router.default_expert {cfg.router.default_expert!r}: not 'auto' nor an expert ({names})")
    embedder = build_embedder(cfg.embedding.spec())
    input_size = max((e.input_size for e in experts), key=lambda s: s[0] * s[1])
    t0 = time.perf_counter()

    def cache_for(sources: Any, path: Path) -> FrameCache:
        key = cache_key(cfg, sources, input_size)
        if cfg.grpo.cost_weight > 0 and path.is_file() and FrameCache.load(path).costs is None:
            path.unlink()  # an older cache without expert times: the cost-aware ranking needs them
        cache, reused = load_or_build(path, key, lambda: build_cache(experts, embedder, sources, input_size,
                                                                    cfg.batch_size, key, progress))
        say(f"{'reused' if reused else 'built'} {path} ({len(cache)} frames)")
        return cache

    train = cache_for(cfg.data.train, cfg.cache_path)
    val = cache_for(cfg.data.val, cfg.cache_path.with_name(cfg.cache_path.stem + "_val.pt")) if cfg.data.val else None
    cache_s = time.perf_counter() - t0
    policy = PolicyNet(int(train.emb.shape[1]), len(experts), cfg.policy.hidden, cfg.policy.dropout)
    state = resume_state
    if state is None:
        policy.set_normalization(train.emb.float())

    def on_epoch(row: dict[str, Any], st: dict[str, Any]) -> None:
        with atomic_path(ckpt) as tmp:
            torch.save(st, tmp)
        _write_log(out / "log.csv", st["log"])
        if row["epoch"] % cfg.grpo.log_every == 0 or row["epoch"] == cfg.grpo.epochs:
            say(f"epoch {row['epoch']}/{cfg.grpo.epochs}  reward {row['reward']:.3f}  policy {row['policy_loss']:+.4f}"
                f"  scale {row['scale_loss']:.4f}  agree {row['agree']:.3f}"
                + (f"  val_rmse {row['val_rmse']:.4f}" if row["val_rmse"] is not None else ""))

    t1 = time.perf_counter()
    result = train_policy(policy, train, cfg.grpo, cfg.seed, val, state, on_epoch)
    policy.load_state_dict(result["best_state"])
    ro = cfg.router
    default = margin = d = None
    margins: list[dict[str, float]] = []
    if ro.default_expert is not None:
        d = default_expert_index(train, cfg.grpo) if ro.default_expert == "auto" else names.index(ro.default_expert)
        margin, margins = select_margin(policy, val, d, ro.margin if isinstance(ro.margin, list) else [ro.margin])
        default = names[d]
        say(f"default expert {default}, margin {margin:g}")
    modes = ro.scale if isinstance(ro.scale, list) else [ro.scale]
    focal = [e.uses_focal for e in experts]
    choices = choice_abs_rel(policy, val, d, margin or 0.0)[1] if val is not None and len(modes) > 1 else None
    scale, scale_rows = select_scale(policy, val, choices, list(modes), focal)
    if len(modes) > 1:
        say(f"scale: {scale}")
    mask = scale_mask(scale, focal)
    scale_experts = None if scale == "all" else [n for n, k in zip(names, mask) if k]
    router = Router(experts, embedder, policy.eval(), input_size=input_size, use_scale=scale != "none",
                    default_expert=default, margin=margin or 0.0, scale_experts=scale_experts)
    summary = {"epochs": cfg.grpo.epochs, "best": result["best"], "train_frames": len(train),
               "default_expert": default, "margin": margin, "margins": margins, "scale": scale,
               "scales": scale_rows, "scale_experts": scale_experts,
               "val_frames": len(val) if val is not None else 0, "cache_s": cache_s,
               "grpo_s": time.perf_counter() - t1, "experts": names,
               "train_domains": sorted(set(train.domains)), "seed": cfg.seed}
    router.save_pretrained(out / "model", extra={"training": summary})
    write_json_atomic(out / "metrics.json", {**summary, "log": result["log"]})
    return summary
