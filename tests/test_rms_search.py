"""The real search end to end (micro preset: real training, compression, benchmarks), the kill-and-resume
property, resuming a trial from its checkpoint, and the executors (process pool, Ray protocol)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import Future
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.rms import TrialStore, load_search_config, run_search
from rtdepth.rms.executors import LocalExecutor, RayExecutor, make_executor
from rtdepth.rms.jobs import run_config, run_job
from rtdepth.rms.search import RMSSearch

REPO = Path(__file__).resolve().parents[1]


def _choice(res):
    return {k: res["choice"][k] for k in ("B*", "D*", "L*", "Q*", "feasible")}


def _rels(res):
    return {r["hash"]: r["rel"] for k in "123" for r in res["steps"][k]["trials"]}


@pytest.fixture(scope="module")
def micro(tmp_path_factory):
    """The micro preset run once, uninterrupted, through the command line."""
    out = tmp_path_factory.mktemp("rms") / "micro"
    t0 = time.perf_counter()
    res = CliRunner().invoke(app, ["rms", "--preset", "micro", "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    wall = time.perf_counter() - t0
    return out, json.loads((out / "result.json").read_text()), res.output, wall


def test_micro_search_end_to_end(micro):
    from rtdepth.data import load_dataset
    from rtdepth.deploy import load_runtime
    from rtdepth.engine import evaluate, load_any

    out, res, output, _ = micro
    ch = res["choice"]
    assert ch["B*"] == "speed_050" and ch["L*"] == "SigL" and ch["D*"] in ("ori", "ori+flip")
    assert ch["Q*"] == "fp16" and ch["feasible"]  # the smaller of the two schemes, within the wide budgets
    assert "Q* = fp16" in output
    s1, s2, s3 = (res["steps"][k] for k in "123")
    # step 1's REL is the saved model's REL on the validation split, re-evaluated independently
    trial = TrialStore(out / "trials").dir(s1["selection"]["chosen"])
    val = load_dataset("folder", str(out / "data"), split="val")
    again = evaluate(load_any(trial / "run" / "model"), val, progress=False)
    assert again["abs_rel"] == pytest.approx(s1["trials"][0]["rel"], rel=1e-6)
    assert s1["trials"][0]["latency_ms"] > 0 and s1["trials"][0]["backend"] == "torch"
    # step 2: both recipes trained; the chosen one has the lowest REL
    rels = {r["recipe"]: r["rel"] for r in s2["trials"]}
    assert set(rels) == {"ori", "ori+flip"} and rels[ch["D*"]] == min(rels.values())
    # step 3: FP32 keeps W*'s REL exactly, FP16 within rounding, at about half the size
    w_rel = rels[ch["D*"]]
    q = {r["scheme"]: r for r in s3["trials"]}
    assert q["fp32"]["rel"] == pytest.approx(w_rel, rel=1e-6)
    assert q["fp16"]["rel"] == pytest.approx(w_rel, rel=1e-2)
    assert 0.45 < q["fp16"]["size_bytes"] / q["fp32"]["size_bytes"] < 0.55
    assert res["trials"] == {"run": 7, "cached": 1, "failed": 0}  # ori/SigL of step 2 is step 1's trial
    # the deployable artifact
    rt = load_runtime(out / "final")
    assert rt.precision == "fp16" and rt.input_size == (64, 64)
    depth = rt.predict(val[0]["image"])
    assert depth.shape == (1, 1, 64, 64) and torch.isfinite(depth).all()
    for name in ("report.md", "report.html", "search.yaml", "plots/rel_latency.png"):
        assert (out / name).is_file(), name


def test_kill_and_resume_finishes_with_the_same_choice(micro, tmp_path):
    _, ref, _, _ = micro
    out = tmp_path / "killed"
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "rtdepth.cli", "rms", "--preset", "micro", "--out", str(out),
                             "--no-progress"], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=open(tmp_path / "stderr.txt", "w"))
    deadline = time.time() + 120
    finished: list[Path] = []
    try:
        while time.time() < deadline and proc.poll() is None:
            finished = list(out.glob("trials/*/result.json"))
            if finished:
                break
            time.sleep(0.02)
        assert finished, "the search never finished a trial: " + (tmp_path / "stderr.txt").read_text()[-2000:]
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert not (out / "result.json").exists(), "killed too late: the search had already finished"
    store = TrialStore(out / "trials")
    done = {p.parent.name: (p.stat().st_mtime_ns, store.attempts(p.parent.name))
            for p in out.glob("trials/*/result.json")}
    assert done
    res = run_search(load_search_config(preset="micro"), out, progress=False)  # rerun, here
    assert _choice(res) == _choice(ref)
    assert _rels(res).keys() == _rels(ref).keys()  # the same trials (hashes do not depend on the folder)
    for h, rel in _rels(ref).items():
        assert _rels(res)[h] == pytest.approx(rel, rel=1e-5)
    for h, (mtime, attempts) in done.items():  # finished work was not repeated
        assert (out / "trials" / h / "result.json").stat().st_mtime_ns == mtime
        assert store.attempts(h) == attempts == 1
    assert res["trials"]["cached"] >= len(done) and res["trials"]["run"] >= 1


def test_interrupted_training_trial_resumes_from_its_checkpoint(tmp_path):
    from rtdepth.engine import validate_config
    from rtdepth.engine.trainer import Trainer

    cfg = load_search_config(preset="micro", overrides=["training.epochs=2"])
    plans = {}
    for name in ("whole", "cut"):
        s = RMSSearch(cfg, tmp_path / name, progress=False)
        s.prepare_data()
        plans[name] = (s, s.train_trial(cfg.candidates[0], "ori+flip", s.step1_loss(), "step2"))
    (s_w, p_w), (s_c, p_c) = plans["whole"], plans["cut"]
    assert p_w.hash == p_c.hash
    whole = run_job(s_w._job(p_w))
    # the cut trial: its first epoch ran (checkpoint written), then the process "died"
    run_dir = s_c.store.dir(p_c.hash) / "run"
    Trainer(validate_config(run_config(p_c.spec, str(s_c.data_root), run_dir)), progress=False).train(
        stop_after_epoch=1)
    assert (run_dir / "checkpoint.pt").is_file() and not (run_dir / "metrics.json").exists()
    cut = run_job(s_c._job(p_c))
    assert whole["status"] == cut["status"] == "ok"
    assert cut["train"]["resumed"] is True and whole["train"]["resumed"] is False
    assert cut["train"]["steps"] == whole["train"]["steps"] == 4
    assert cut["rel"] == pytest.approx(whole["rel"], rel=1e-6)  # the engine's exact resume


# --- executors ------------------------------------------------------------------------------------------------
def test_process_executor_runs_in_spawned_workers_with_their_thread_count():
    idle = make_executor("process", workers=3, threads=2)  # workers start on the first submit
    assert idle.slots == 3
    idle.shutdown()
    ex = make_executor("process", workers=1, threads=1)
    try:
        futs = [ex.submit(os.getpid) for _ in range(3)] + [ex.submit(torch.get_num_threads)]
        pids = {f.result(timeout=120) for f in futs[:3]}
        assert len(pids) == 1 and os.getpid() not in pids and futs[3].result() == 1
        with pytest.raises(ValueError):
            ex.submit(int, "x").result()
    finally:
        ex.shutdown()


def test_local_executor_delivers_results_and_errors():
    ex = LocalExecutor(threads=1)
    assert ex.submit(sum, [1, 2, 3]).result() == 6
    fut = ex.submit(int, "x")
    with pytest.raises(ValueError):
        fut.result()
    with pytest.raises(ValueError, match="unknown executor"):
        make_executor("slurm")
    with pytest.raises(ValueError, match="ray executor only"):
        make_executor("process", address="ray://head:10001")


class FakeRay:
    """Ray's interface as the executor uses it: init, remote(num_cpus=...), ObjectRef.future(), shutdown."""

    def __init__(self):
        self.calls, self.inited, self.shut = [], None, False

    def is_initialized(self):
        return self.inited is not None

    def init(self, address=None, **opts):
        self.inited = {"address": address, **opts}

    def cluster_resources(self):
        return {"CPU": 8.0}

    def shutdown(self):
        self.shut = True

    def remote(self, num_cpus):
        ray = self

        class Remote:
            def __init__(self, fn):
                self.fn = fn

            def remote(self, *args):
                ray.calls.append((num_cpus, args))
                fut: Future = Future()
                fut.set_result(self.fn(*args))

                class Ref:
                    def future(self):
                        return fut

                return Ref()

        return Remote


def test_ray_executor_protocol_with_a_stand_in():
    ray = FakeRay()
    ex = RayExecutor(address="ray://head:10001", threads=2, ray_module=ray)
    assert ray.inited["address"] == "ray://head:10001" and ex.slots == 4  # 8 CPUs / 2 threads per trial
    assert ex.submit(sum, [1, 2]).result() == 3
    assert ray.calls[0][0] == 2 and ray.calls[0][1][0] is sum  # num_cpus = threads; the function by reference
    assert torch.get_num_threads() == 2  # the task body set the worker's thread count
    torch.set_num_threads(1)
    ex.shutdown()
    assert ray.shut


def test_ray_missing_gives_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ImportError, match=r"pip install 'rtdepth\[ray\]'"):
        make_executor("ray")


@pytest.mark.slow
def test_micro_search_on_a_process_pool(micro, tmp_path):
    _, ref, _, _ = micro
    cfg = load_search_config(preset="micro", overrides=["executor.kind=process", "executor.workers=2",
                                                        "executor.threads=1"])
    res = run_search(cfg, tmp_path / "pool", progress=False)
    assert _choice(res) == _choice(ref)
    for h, rel in _rels(ref).items():
        assert _rels(res)[h] == pytest.approx(rel, rel=1e-5)
    pids = {line.split("pid=")[1] for h in _rels(res)
            for line in (tmp_path / "pool" / "trials" / h / "attempts.log").read_text().splitlines()}
    assert str(os.getpid()) not in pids  # the training trials ran in the pool's workers


@pytest.mark.slow
def test_micro_search_on_a_local_ray_cluster(micro, tmp_path):
    pytest.importorskip("ray")
    _, ref, _, _ = micro
    cfg = load_search_config(preset="micro", overrides=["executor.kind=ray", "executor.workers=2"])
    res = run_search(cfg, tmp_path / "ray", progress=False)
    assert _choice(res) == _choice(ref)
    for h, rel in _rels(ref).items():
        assert _rels(res)[h] == pytest.approx(rel, rel=1e-5)


@pytest.mark.slow
def test_quick_preset_runs_and_reruns_from_cache(tmp_path):
    from rtdepth.deploy import load_runtime

    out = tmp_path / "q"
    runner = CliRunner()
    res = runner.invoke(app, ["rms", "--preset", "quick", "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    first = json.loads((out / "result.json").read_text())
    assert len(first["steps"]["1"]["trials"]) == 3 and len(first["steps"]["2"]["trials"]) == 6
    assert len(first["steps"]["3"]["trials"]) == 4 and first["trials"]["failed"] == 0
    assert load_runtime(out / "final").input_size == (96, 128)
    res = runner.invoke(app, ["rms", "--preset", "quick", "--out", str(out), "--no-progress"])
    second = json.loads((out / "result.json").read_text())
    assert second["trials"]["run"] == 0 and _choice(second) == _choice(first)


def test_a_relative_expert_is_evaluated_as_is_with_alignment(tmp_path):
    pytest.importorskip("transformers")
    from rtdepth.engine import load_any

    from experts_fixtures import tiny_hf_config

    tiny = json.dumps({"weights": None, "hf_config": tiny_hf_config("depth_anything_v2_small")})  # JSON is YAML
    cfg = load_search_config(preset="micro", overrides=[
        "candidates=[{name: depth_anything_v2_small, train: false, align: scale_shift, "
        f"options: {tiny}}}]"])
    s = RMSSearch(cfg, tmp_path / "e", progress=False)
    s.prepare_data()
    p = s.eval_trial(cfg.candidates[0])
    assert p.spec["kind"] == "eval" and p.spec["align"] == "scale_shift"
    rec = run_job(s._job(p))
    assert rec["status"] == "ok" and rec["metrics"]["align"] == "scale_shift"
    assert rec["metrics"]["align_space"] == "disparity" and rec["rel"] == rec["metrics"]["abs_rel"]
    # a randomly initialised tiny net, aligned: AbsRel measured 0.65-0.68 over five runs (its init is not
    # seeded); the band is that spread with a margin
    assert 0.5 < rec["rel"] < 0.8, rec["rel"]
    model = load_any(s.store.dir(p.hash) / rec["model"])  # saved self-contained: rebuilt offline
    assert model.output_kind == "relative_inverse"
    no_align = RMSSearch(load_search_config(preset="micro", overrides=[
        f"candidates=[{{name: depth_anything_v2_small, train: false, options: {tiny}}}]"]),
        tmp_path / "e", progress=False)
    no_align._data_ident = s._data_ident
    bad = run_job(no_align._job(no_align.eval_trial(no_align.cfg.candidates[0])))
    assert bad["status"] == "failed" and "pass align=" in bad["error"]
