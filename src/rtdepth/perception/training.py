"""Training the assessor and the restorer on degraded synthetic and real frames (resumable, time-bounded).

Each step draws base frames from the pool, a label uniformly over ``LABELS`` (clean + kinds), a severity
uniformly in 1..5 and a fresh seed, degrades at the working resolution (so the severity table holds), then
crops. The assessor minimises ``CE(logits, label) + 0.5·SmoothL1(ŝ, s)`` (s = 0 for clean); the restorer
minimises ``|f(x̃, c) − x|₁`` with the condition ``c`` = a softened one-hot of the true label and s/5.

``python -m rtdepth.perception.training assessor|restorer --out RUN --minutes M [--synthetic DIR ...]
[--real 7SCENES_DIR:FIRST-LAST]``; rerunning the same command resumes from ``RUN/checkpoint.pt``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from ..utils import write_json_atomic
from .degradations import LABELS, degrade
from .frames import FrameSet, load_7scenes_frames, load_folder_frames
from .modelio import save_net
from .nets import COND_DIM, AssessorNet, RestorerNet


def build_pool(synthetic: list[str], real: list[str]) -> FrameSet:
    """Concatenate synthetic folder datasets and 7-Scenes ranges ``DIR:FIRST-LAST`` into one frame set."""
    sets = [load_folder_frames(d) for d in synthetic]
    for spec in real:
        root, rng = spec.rsplit(":", 1)
        a, b = (int(v) for v in rng.split("-"))
        sets.append(load_7scenes_frames(root, range(a, b + 1)))
    return FrameSet.concat(sets)


def draw(pool: FrameSet, rng: np.random.Generator, n: int, crop: int | None, clean_weight: float = 1.0
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``n`` degraded crops: (degraded ``[n,3,h,w]``, clean ``[n,3,h,w]``, label index, severity)."""
    weights = np.ones(len(LABELS))
    weights[0] = clean_weight
    weights /= weights.sum()
    xs, ys, labels, sevs = [], [], [], []
    for _ in range(n):
        i = int(rng.integers(len(pool)))
        clean = pool.images[i].astype(np.float32) / 255.0
        label = int(rng.choice(len(LABELS), p=weights))
        sev = 0 if label == 0 else int(rng.integers(1, 6))
        x = clean if label == 0 else degrade(clean, LABELS[label], sev, int(rng.integers(2**31)), depth=pool.depth[i])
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
    """A softened one-hot (as an imperfect assessor would give) plus severity/5: ``[n, COND_DIM]``."""
    n = len(labels)
    cond = np.zeros((n, COND_DIM), np.float32)
    noise = rng.dirichlet(np.ones(len(LABELS)), size=n).astype(np.float32)
    amount = rng.uniform(0, smooth, (n, 1)).astype(np.float32)
    cond[:, :len(LABELS)] = (1 - amount) * np.eye(len(LABELS), dtype=np.float32)[labels] + amount * noise
    cond[:, -1] = sevs / 5.0
    return cond


def _schedule(step: int, total: int, lr: float) -> float:
    warm = max(1, total // 50)
    if step < warm:
        return lr * (step + 1) / warm
    return 0.5 * lr * (1 + np.cos(np.pi * min(1.0, (step - warm) / max(1, total - warm))))


def train(kind: str, pool: FrameSet, out: Path, *, steps: int, batch: int, crop: int, minutes: float,
          lr: float = 2e-3, seed: int = 0, full_frame_fraction: float = 0.2, log_every: int = 25) -> dict[str, Any]:
    """Train ``kind`` ('assessor' or 'restorer') for ``steps`` (stopping at ``minutes`` of wall time;
    rerun to resume). The last ``full_frame_fraction`` of the assessor's steps see whole frames."""
    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    net = AssessorNet() if kind == "assessor" else RestorerNet()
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
    while state["step"] < steps and (time.time() - t0) / 60 < minutes:
        step = state["step"]
        for g in opt.param_groups:
            g["lr"] = _schedule(step, steps, lr)
        full = kind == "assessor" and step >= steps * (1 - full_frame_fraction)
        b = batch // 2 if full else batch
        x, y, labels, sevs = draw(pool, rng, b, None if full else crop)
        xt = torch.from_numpy(x)
        if kind == "assessor":
            logits, sev_hat = net(xt)
            loss = F.cross_entropy(logits, torch.from_numpy(labels)) + 0.5 * F.smooth_l1_loss(
                sev_hat, torch.from_numpy(sevs))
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
    a = p.parse_args(argv)
    pool = build_pool(a.synthetic, a.real)
    print(f"pool: {len(pool)} frames from {pool.source}", flush=True)
    res = train(a.kind, pool, a.out, steps=a.steps, batch=a.batch, crop=a.crop, minutes=a.minutes, lr=a.lr,
                seed=a.seed)
    if res["done"]:
        info = {"arch": a.kind, "command": "python -m rtdepth.perception.training " + " ".join(argv or []),
                "data": {"synthetic": a.synthetic, "real": a.real, "frames": len(pool),
                         "labels": list(LABELS), "severities": [1, 2, 3, 4, 5]},
                "steps": a.steps, "batch": a.batch, "crop": a.crop, "lr": a.lr, "seed": a.seed,
                "train_time_s": round(res["wall_s"], 1),
                "machine": "2-core x86_64 shared with other jobs, 1 torch thread, nice 10",
                "final": res["log"][-1] if res["log"] else None}
        write_json_atomic(a.out / "model" / "training.json", info)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
