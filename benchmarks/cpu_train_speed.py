"""CPU training speed of SPEED at 192×256: fp32 vs bf16 autocast (``train.cpu_bf16``) vs channels-last
(``train.channels_last``), on 1 and 2 threads.

Each step is the trainer's (:meth:`rtdepth.engine.Trainer.train_step`): forward under ``torch.autocast("cpu",
bfloat16)`` when bf16 is on, SPEED's loss in float32, backward, Adam step. The variants are measured in
interleaved rounds (variant A step, variant B step, …) so that a change of the shared machine's load hits
them alike; reported are the median wall time per step and samples/s, the median CPU time per step, and
the machine's CPU capability as PyTorch sees it (bf16 is fast only with AVX-512-BF16 or AMX).

    OMP_NUM_THREADS=1 python benchmarks/cpu_train_speed.py --json benchmarks/results/cpu_train_speed.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import torch

from common import host

from rtdepth.losses import create_loss
from rtdepth.models import create_model

VARIANTS = {"fp32": (False, False), "bf16": (True, False), "channels_last": (False, True),
            "bf16+channels_last": (True, True)}


def make_state(bf16: bool, cl: bool, batch: int, size: tuple[int, int]):
    torch.manual_seed(0)
    model = create_model("speed", input_size=size).train()
    if cl:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), 1e-4, amsgrad=True)
    x = torch.rand(batch, 3, *size)
    if cl:
        x = x.contiguous(memory_format=torch.channels_last)
    y = 0.1 + 9.9 * torch.rand(batch, 1, size[0] // 4, size[1] // 4)
    return model, opt, x, y


def step(state, bf16: bool, loss_fn) -> None:
    model, opt, x, y = state
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        pred = model(x)
    loss = loss_fn(pred.float(), y, y > 0)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def measure(threads: int, batch: int, steps: int, warmup: int, size: tuple[int, int]) -> dict:
    torch.set_num_threads(threads)
    loss_fn = create_loss("speed")
    states = {k: make_state(*v, batch, size) for k, v in VARIANTS.items()}
    for k, (bf16, _) in VARIANTS.items():
        for _ in range(warmup):
            step(states[k], bf16, loss_fn)
    wall = {k: [] for k in VARIANTS}
    cpu = {k: [] for k in VARIANTS}
    for _ in range(steps):
        for k, (bf16, _) in VARIANTS.items():
            w0, c0 = time.perf_counter(), time.process_time()
            step(states[k], bf16, loss_fn)
            wall[k].append(time.perf_counter() - w0)
            cpu[k].append(time.process_time() - c0)
    out = {}
    for k in VARIANTS:
        w, c = statistics.median(wall[k]), statistics.median(cpu[k])
        out[k] = {"wall_ms_per_step": 1000 * w, "cpu_ms_per_step": 1000 * c, "samples_per_s": batch / w,
                  "samples_per_cpu_s": batch / c}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    size = (192, 256)
    result = {"model": "speed", "input": "192x256", "batch": args.batch, "steps": args.steps,
              "cpu_capability": torch.backends.cpu.get_cpu_capability(), "torch": torch.__version__,
              "machine": host()["cpu"], "cores": host()["cores"], "host": host(),
              "load_before": os.getloadavg()[0], "threads": {}}
    for t in (int(s) for s in args.threads.split(",")):
        result["threads"][str(t)] = measure(t, args.batch, args.steps, args.warmup, size)
        for k, v in result["threads"][str(t)].items():
            print(f"{t} thread(s) {k:20s} {v['samples_per_s']:6.2f} samples/s  "
                  f"({v['wall_ms_per_step']:.0f} ms/step wall, {v['cpu_ms_per_step']:.0f} ms CPU)", flush=True)
    result["load_after"] = os.getloadavg()[0]
    if args.json:
        from rtdepth.utils import write_json_atomic

        write_json_atomic(args.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
