"""DDP: two CPU processes on gloo train like one process with the same global batch."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

from rtdepth.engine import Trainer, load_config
from test_engine_support import tiny_model, write_folder_dataset  # noqa: F401  (fixture)

pytestmark = pytest.mark.usefixtures("tiny_model")


def _overrides(root: Path, out: Path) -> list[str]:
    # no BatchNorm and all pixels valid in every sample: the mean of the two ranks' mean losses equals the
    # mean loss of the global batch, so the averaged gradient must equal the single-process gradient
    return ["model.name=engine_tiny", "loss.name=l1", "optim.name=sgd", "optim.lr=0.05", "optim.momentum=0.9",
            "train.batch_size=4", "train.epochs=2", "train.num_workers=0", "train.tensorboard=false",
            "train.log_every=1", f"data.root={root}", f"out={out}"]


def _worker(rank: int, world: int, port: int, root: str, out: str, result_dir: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    from rtdepth.engine.distributed import cleanup
    from test_engine_support import register_tiny

    register_tiny()  # already there when forked; needed when spawned

    trainer = Trainer(load_config(None, _overrides(Path(root), Path(out))), progress=False)
    assert trainer.dist.world_size == world and trainer.loader.batch_size == 2
    trainer.train()
    torch.save({"state": trainer.model.state_dict(), "losses": trainer.step_losses,
                "grads": [p.grad.clone() for p in trainer.model.parameters()],
                "metrics": trainer.last_metrics},
               Path(result_dir) / f"rank{rank}.pt")
    cleanup()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ddp_two_gloo_processes_match_single_process(tmp_path):
    if not torch.distributed.is_available() or not torch.distributed.is_gloo_available():
        pytest.skip("torch.distributed with gloo is not available in this build")
    root = write_folder_dataset(tmp_path / "tiny", n_train=8, n_val=2)
    # the single-process reference first: it also imports everything, so that forked ranks start at once
    single = Trainer(load_config(None, _overrides(root, tmp_path / "single")), progress=False)
    single.train()
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    mp.start_processes(_worker, args=(2, _free_port(), str(root), str(tmp_path / "ddp"), str(tmp_path)),
                       nprocs=2, join=True, start_method=method)
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=False)
    r1 = torch.load(tmp_path / "rank1.pt", weights_only=False)
    # both ranks hold the same averaged gradient and the same weights, bit for bit
    assert all(torch.equal(a, b) for a, b in zip(r0["grads"], r1["grads"]))
    assert all(torch.equal(r0["state"][k], r1["state"][k]) for k in r0["state"])
    assert r0["losses"] == r1["losses"] and len(r0["losses"]) == 4  # 2 epochs × 8 samples / global batch 4
    assert r0["metrics"] == r1["metrics"]  # rank 0's validation was broadcast
    # ... and they equal one process trained on the same global batches
    assert r0["losses"] == pytest.approx(single.step_losses, rel=1e-5)
    for k, v in single.model.state_dict().items():
        torch.testing.assert_close(r0["state"][k], v, rtol=1e-5, atol=1e-6)
    # rank 0 alone wrote the run folder
    summary = json.loads((tmp_path / "ddp" / "metrics.json").read_text())
    assert summary["world_size"] == 2 and summary["samples_seen"] == 16
    ckpt = torch.load(tmp_path / "ddp" / "checkpoint.pt", weights_only=False)
    assert ckpt["world_size"] == 2 and len(ckpt["rng"]) == 2  # every rank's RNG streams
