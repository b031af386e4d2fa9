"""Training the assessor and the restorer on degraded synthetic and real frames (resumable, time-bounded).

Each step draws base frames from the pool, a label over ``LABELS`` (clean + kinds; uniform unless
``--label-weights`` says otherwise), a severity uniformly in 1..5 and a fresh seed, degrades at the working
resolution (so the severity table holds), then crops. With ``--teacher DIR --distill α`` the assessor also
matches a trained assessor's softened outputs (knowledge distillation, Hinton et al. 2015): the loss gains
``α·T²·KL(softmax(z_t/T) ‖ softmax(z/T))`` with T = 2, which carries the teacher's behaviour on the real
frames (what it learned to call clean there) into a smaller network. With ``--base-jpeg P:QLO-QHI`` a fraction P of the base
frames is first JPEG-encoded at a quality drawn from QLO..QHI, whatever the label: camera frames arrive as
JPEGs, and a frame compressed that mildly is *clean* (the ``jpeg`` class starts at quality 45, severity 1). The assessor minimises ``CE(logits, label) + 0.5·SmoothL1(ŝ, s)`` (s = 0 for clean); the restorer
minimises ``|f(x̃, c) − x|₁`` with the condition ``c`` = a softened one-hot of the true label and s/5.

``python -m rtdepth.perception.training assessor|restorer --out RUN --minutes M [--synthetic DIR ...]
[--real 7SCENES_DIR:FIRST-LAST] [--variant NAME] [--init MODEL_DIR] [--snapshot-every N]``; ``--variant``
picks the architecture from ``ASSESSOR_VARIANTS`` / ``RESTORER_VARIANTS``; ``--init`` starts from a trained
model folder (fine-tuning with a new recipe; for another variant, every tensor whose name and shape match is
copied and the rest keeps its fresh initialisation); ``--snapshot-every N`` also writes ``RUN/step_N/`` model
folders for a validation split to choose from; rerunning the same command resumes from
``RUN/checkpoint.pt``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from ..utils import write_json_atomic
from .degradations import degrade, jpeg
from .frames import FrameSet, load_7scenes_frames, load_folder_frames
from .modelio import load_net, save_net
from .nets import ASSESSOR_VARIANTS, RESTORER_VARIANTS, AssessorNet, RestorerNet
from .registry import labels as registered_labels

_NETS = {"assessor": (AssessorNet, ASSESSOR_VARIANTS, "assessor_tiny"),
         "restorer": (RestorerNet, RESTORER_VARIANTS, "restorer_film")}


def build_net(kind: str, variant: str | None = None) -> torch.nn.Module:
    """A freshly initialised network of ``kind`` in ``variant`` (the kind's default variant when None)."""
    net_cls, variants, default = _NETS[kind]
    variant = variant or default
    if variant not in variants:
        raise ValueError(f"--variant: {variant!r} is not a {kind} variant; choose one of {list(variants)}")
    n = len(registered_labels())  # the registered labels: clean + every kind
    return net_cls(dataclasses.replace(variants[variant], **({"num_classes": n} if kind == "assessor" else {"cond_dim": n + 1})))


def _block(key: str) -> str:
    """The block a state-dict key belongs to: its first two dotted parts (``features.3.1.weight`` →
    ``features.3``)."""
    return ".".join(key.split(".")[:2])


def init_from(net: torch.nn.Module, source: Path, kind: str) -> tuple[int, int]:
    """Copy into ``net`` every block of the model folder ``source`` (see :func:`_block`) whose tensors match
    in name and shape, all of them — a block that changed keeps its fresh initialisation, even where one of
    its tensors happens to have the same shape; returns (copied tensors, total tensors of ``net``). Raises
    when ``source`` is another kind or nothing matches."""
    src, cfg = load_net(source)
    if cfg.get("arch") != kind:
        raise ValueError(f"--init {source}: a {cfg.get('arch')} model, but training a {kind}")
    mine, theirs = net.state_dict(), src.state_dict()

    def shapes(sd: dict, block: str) -> dict:
        return {k: tuple(v.shape) for k, v in sd.items() if _block(k) == block}

    fits = {b for b in map(_block, mine) if shapes(mine, b) == shapes(theirs, b)}
    same = {k: v for k, v in theirs.items() if _block(k) in fits}
    if not same:
        raise ValueError(f"--init {source}: no tensor of it fits this {kind}'s architecture")
    mine.update(same)
    net.load_state_dict(mine)
    return len(same), len(mine)


def build_pool(synthetic: list[str], real: list[str]) -> FrameSet:
    """Concatenate synthetic folder datasets and 7-Scenes ranges ``DIR:FIRST-LAST`` into one frame set."""
    sets = [load_folder_frames(d) for d in synthetic]
    for spec in real:
        root, rng = spec.rsplit(":", 1)
        a, b = (int(v) for v in rng.split("-"))
        sets.append(load_7scenes_frames(root, range(a, b + 1)))
    return FrameSet.concat(sets)


def parse_label_weights(spec: str | None) -> np.ndarray:
    """``"clean=2,defocus=1.5"`` → sampling weights over ``LABELS`` (unnamed labels weigh 1), normalised."""
    w = np.ones(len(registered_labels()))
    for part in filter(None, (spec or "").split(",")):
        name, _, val = part.partition("=")
        if name not in registered_labels() or not val:
            raise ValueError(f"--label-weights: {part!r} is not LABEL=WEIGHT with LABEL in {list(registered_labels())}")
        w[registered_labels().index(name)] = float(val)
    if (w < 0).any() or w.sum() <= 0:
        raise ValueError(f"--label-weights: weights must be >= 0 with a positive sum, got {spec!r}")
    return w / w.sum()


def parse_base_jpeg(spec: str | None) -> tuple[float, int, int]:
    """``"0.5:70-95"`` → (probability 0.5, quality 70..95); None → no base compression."""
    if not spec:
        return 0.0, 95, 95
    try:
        p, q = spec.split(":")
        lo, hi = (int(v) for v in q.split("-"))
        prob = float(p)
    except ValueError:
        raise ValueError(f"--base-jpeg must look like P:QLO-QHI (e.g. 0.5:70-95), got {spec!r}") from None
    if not (0 <= prob <= 1 and 1 <= lo <= hi <= 100):
        raise ValueError(f"--base-jpeg: need 0 <= P <= 1 and 1 <= QLO <= QHI <= 100, got {spec!r}")
    return prob, lo, hi


def draw(pool: FrameSet, rng: np.random.Generator, n: int, crop: int | None,
         weights: np.ndarray | None = None, base_jpeg: tuple[float, int, int] = (0.0, 95, 95)
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``n`` degraded crops: (degraded ``[n,3,h,w]``, clean ``[n,3,h,w]``, label index, severity).

    ``weights``: label sampling probabilities (uniform if None); ``base_jpeg`` = (p, qlo, qhi): with
    probability p the base frame is JPEG-compressed at quality ~ U{qlo..qhi} before the degradation (and is
    then also the restoration target)."""
    weights = np.full(len(registered_labels()), 1.0 / len(registered_labels())) if weights is None else weights
    xs, ys, labels, sevs = [], [], [], []
    for _ in range(n):
        i = int(rng.integers(len(pool)))
        clean = pool.images[i].astype(np.float32) / 255.0
        if base_jpeg[0] > 0 and rng.random() < base_jpeg[0]:
            clean = jpeg(clean, int(rng.integers(base_jpeg[1], base_jpeg[2] + 1)))
        label = int(rng.choice(len(registered_labels()), p=weights))
        sev = 0 if label == 0 else int(rng.integers(1, 6))
        x = clean if label == 0 else degrade(clean, registered_labels()[label], sev, int(rng.integers(2**31)), depth=pool.depth[i])
        if rng.random() < 0.5:
            x, clean = x[:, ::-1], clean[:, ::-1]
        if crop is not None:
            h, w = x.shape[:2]
            r0, c0 = int(rng.integers(h - crop + 1)), int(rng.integers(w - crop + 1))
            x, clean = x[r0:r0 + crop, c0:c0 + crop], clean[r0:r0 + crop, c0:c0 + crop]
        xs.append(x.transpose(2, 0, 1))
        ys.append(clean.transpose(2, 0, 1))
        labels.append(label)
        sevs.append(sev)
    return (np.ascontiguousarray(np.stack(xs)), np.ascontiguousarray(np.stack(ys)), np.array(labels),
            np.array(sevs, np.float32))


def soft_condition(labels: np.ndarray, sevs: np.ndarray, rng: np.random.Generator, smooth: float = 0.15
                   ) -> np.ndarray:
    """A softened one-hot (as an imperfect assessor would give) plus severity/5: ``[n, labels + 1]``."""
    n = len(labels)
    cond = np.zeros((n, len(registered_labels()) + 1), np.float32)
    noise = rng.dirichlet(np.ones(len(registered_labels())), size=n).astype(np.float32)
    amount = rng.uniform(0, smooth, (n, 1)).astype(np.float32)
    cond[:, :len(registered_labels())] = (1 - amount) * np.eye(len(registered_labels()), dtype=np.float32)[labels] + amount * noise
    cond[:, -1] = sevs / 5.0
    return cond


class SampleBuffer:
    """A replay buffer of whole degraded frames, refreshed ``fresh`` frames per step and cropped per use.

    Degrading a frame costs more CPU than a training step spends on it (Poisson noise, haze), so each
    degraded frame is kept for a while and reused under different random crops and flips: with a buffer of
    ``size`` and ``fresh`` new frames per step, a frame lives ``size/fresh`` steps and is drawn about
    ``batch/fresh`` times. ``fresh = batch`` and ``size = batch`` is plain on-the-fly sampling. Frames are
    stored as float16 (degraded) and uint8-exact float16 (clean)."""

    def __init__(self, pool: FrameSet, rng: np.random.Generator, size: int, weights: np.ndarray | None,
                 base_jpeg: tuple[float, int, int]) -> None:
        self.pool, self.rng, self.weights, self.base_jpeg = pool, rng, weights, base_jpeg
        x, y, self.labels, self.sevs = draw(pool, rng, size, None, weights, base_jpeg)
        self.x, self.y = x.astype(np.float16), y.astype(np.float16)

    def refresh(self, fresh: int) -> None:
        idx = self.rng.choice(len(self.x), size=min(fresh, len(self.x)), replace=False)
        x, y, labels, sevs = draw(self.pool, self.rng, len(idx), None, self.weights, self.base_jpeg)
        self.x[idx], self.y[idx], self.labels[idx], self.sevs[idx] = x, y, labels, sevs

    def sample(self, n: int, crop: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        idx = self.rng.integers(len(self.x), size=n)
        x, y = self.x[idx].astype(np.float32), self.y[idx].astype(np.float32)
        if self.rng.random() < 0.5:  # flips are drawn at storage time too; a second one per batch
            x, y = x[..., ::-1], y[..., ::-1]
        if crop is not None:
            h, w = x.shape[2:]
            xs, ys = [], []
            for j in range(n):
                r0, c0 = int(self.rng.integers(h - crop + 1)), int(self.rng.integers(w - crop + 1))
                xs.append(x[j, :, r0:r0 + crop, c0:c0 + crop])
                ys.append(y[j, :, r0:r0 + crop, c0:c0 + crop])
            x, y = np.stack(xs), np.stack(ys)
        return np.ascontiguousarray(x), np.ascontiguousarray(y), self.labels[idx].copy(), self.sevs[idx].copy()


def distillation_loss(student: torch.Tensor, teacher: torch.Tensor, temperature: float) -> torch.Tensor:
    """``T²·KL(softmax(t/T) ‖ softmax(s/T))``, batch mean (the T² keeps its gradient scale independent of T)."""
    t = temperature
    return F.kl_div(F.log_softmax(student / t, dim=1), F.log_softmax(teacher / t, dim=1), log_target=True,
                    reduction="batchmean") * t * t


def _schedule(step: int, total: int, lr: float) -> float:
    warm = max(1, total // 50)
    if step < warm:
        return lr * (step + 1) / warm
    return 0.5 * lr * (1 + np.cos(np.pi * min(1.0, (step - warm) / max(1, total - warm))))


def train(kind: str, pool: FrameSet, out: Path, *, steps: int, batch: int, crop: int, minutes: float,
          lr: float = 2e-3, seed: int = 0, full_frame_fraction: float = 0.2, log_every: int = 25,
          weights: np.ndarray | None = None, base_jpeg: tuple[float, int, int] = (0.0, 95, 95),
          init: Path | None = None, buffer: int = 0, reuse: float = 1.0, variant: str | None = None,
          snapshot_every: int = 0, teacher: Path | None = None, distill: float = 0.0,
          temperature: float = 2.0) -> dict[str, Any]:
    """Train ``kind`` ('assessor' or 'restorer') for ``steps`` (stopping at ``minutes`` of wall time;
    rerun to resume). The last ``full_frame_fraction`` of the assessor's steps see whole frames. ``init``:
    a model folder to start from (ignored when resuming from a checkpoint; see :func:`init_from`);
    ``variant``: the architecture (the kind's default when None); ``snapshot_every > 0`` also saves
    ``out/step_N/`` model folders every that many steps. ``buffer > 0`` trains from a
    :class:`SampleBuffer` of that many whole frames, each step refreshing ``batch / reuse`` of them (the
    buffer is refilled on resume)."""
    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    net = build_net(kind, variant)
    if init is not None:
        copied, total = init_from(net, init, kind)
        print(f"init from {init}: {copied} of {total} tensors", flush=True)
    if teacher is not None and kind != "assessor":
        raise ValueError("--teacher: distillation is for the assessor")
    teacher_net = load_net(teacher)[0].eval() if teacher is not None and distill > 0 else None
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    ckpt_path = out / "checkpoint.pt"
    state = {"step": 0, "wall_s": 0.0, "log": []}
    if ckpt_path.is_file():
        ck = torch.load(ckpt_path, weights_only=False)
        net.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        state = ck["state"]
    rng = np.random.default_rng([seed, state["step"]])
    t0 = time.time()
    wall0 = state["wall_s"]
    net.train()
    buf = SampleBuffer(pool, rng, buffer, weights, base_jpeg) if buffer > 0 else None
    while state["step"] < steps and (time.time() - t0) / 60 < minutes:
        step = state["step"]
        for g in opt.param_groups:
            g["lr"] = _schedule(step, steps, lr)
        full = kind == "assessor" and step >= steps * (1 - full_frame_fraction)
        b = batch // 2 if full else batch
        if buf is not None:
            buf.refresh(max(1, int(round(b / reuse))))
            x, y, labels, sevs = buf.sample(b, None if full else crop)
        else:
            x, y, labels, sevs = draw(pool, rng, b, None if full else crop, weights, base_jpeg)
        xt = torch.from_numpy(x)
        if kind == "assessor":
            logits, sev_hat = net(xt)
            loss = F.cross_entropy(logits, torch.from_numpy(labels)) + 0.5 * F.smooth_l1_loss(
                sev_hat, torch.from_numpy(sevs))
            if teacher_net is not None:
                loss = loss + distill * distillation_loss(logits, teacher_net(xt)[0].detach(), temperature)
            acc = float((logits.argmax(1).numpy() == labels).mean())
        else:
            cond = torch.from_numpy(soft_condition(labels, sevs, rng))
            pred = net(xt, cond)
            loss = (pred - torch.from_numpy(y)).abs().mean()
            acc = float("nan")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        state["step"] = step + 1
        if state["step"] % log_every == 0 or state["step"] == steps:
            state["wall_s"] = wall0 + time.time() - t0
            state["log"].append({"step": state["step"], "loss": float(loss.detach()), "acc": acc, "wall_s": state["wall_s"]})
            print(json.dumps(state["log"][-1]), flush=True)
            torch.save({"model": net.state_dict(), "opt": opt.state_dict(), "state": state}, ckpt_path)
        if snapshot_every > 0 and state["step"] % snapshot_every == 0 and state["step"] < steps:
            net.eval()
            save_net(net, out / f"step_{state['step']}", kind)
            net.train()
    state["wall_s"] = wall0 + time.time() - t0
    torch.save({"model": net.state_dict(), "opt": opt.state_dict(), "state": state}, ckpt_path)
    done = state["step"] >= steps
    if done:
        net.eval()
        save_net(net, out / "model", kind)
    return {"done": done, **state}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("kind", choices=["assessor", "restorer"])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--synthetic", nargs="*", default=[])
    p.add_argument("--real", nargs="*", default=[])
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--crop", type=int, default=128)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--label-weights", default=None, help="label sampling weights, e.g. clean=2,defocus=1.5")
    p.add_argument("--base-jpeg", default=None, help="P:QLO-QHI, e.g. 0.5:70-95: compress base frames mildly")
    p.add_argument("--full-frames", type=float, default=0.2, help="fraction of the last assessor steps on whole frames")
    p.add_argument("--init", type=Path, default=None, help="a trained model folder to start from")
    p.add_argument("--variant", default=None, help="architecture: assessor_tiny (default), assessor_fast; restorer_film")
    p.add_argument("--snapshot-every", type=int, default=0, help="also save RUN/step_N/ model folders")
    p.add_argument("--teacher", type=Path, default=None, help="assessor folder to distil from (with --distill)")
    p.add_argument("--distill", type=float, default=0.0, help="weight of the distillation term")
    p.add_argument("--buffer", type=int, default=0, help="replay buffer of whole degraded frames (0: none)")
    p.add_argument("--reuse", type=float, default=1.0, help="with --buffer: uses per degraded frame")
    a = p.parse_args(argv)
    weights, base_jpeg = parse_label_weights(a.label_weights), parse_base_jpeg(a.base_jpeg)
    pool = build_pool(a.synthetic, a.real)
    print(f"pool: {len(pool)} frames from {pool.source}", flush=True)
    res = train(a.kind, pool, a.out, steps=a.steps, batch=a.batch, crop=a.crop, minutes=a.minutes, lr=a.lr,
                seed=a.seed, full_frame_fraction=a.full_frames, weights=weights, base_jpeg=base_jpeg, init=a.init,
                buffer=a.buffer, reuse=a.reuse, variant=a.variant, snapshot_every=a.snapshot_every,
                teacher=a.teacher, distill=a.distill)
    if res["done"]:
        info = {"arch": a.kind, "command": "python -m rtdepth.perception.training " + " ".join(argv or []),
                "data": {"synthetic": a.synthetic, "real": a.real, "frames": len(pool),
                         "labels": list(registered_labels()), "severities": [1, 2, 3, 4, 5]},
                "label_weights": dict(zip(registered_labels(), np.round(weights, 4).tolist())), "base_jpeg": a.base_jpeg,
                "full_frames": a.full_frames, "buffer": a.buffer, "reuse": a.reuse, "init": str(a.init) if a.init else None,
                "variant": a.variant, "teacher": str(a.teacher) if a.teacher else None, "distill": a.distill,
                "steps": a.steps, "batch": a.batch, "crop": a.crop, "lr": a.lr, "seed": a.seed,
                "train_time_s": round(res["wall_s"], 1),
                "machine": "2-core x86_64 shared with other jobs, 1 torch thread, nice 10",
                "final": res["log"][-1] if res["log"] else None}
        write_json_atomic(a.out / "model" / "training.json", info)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
