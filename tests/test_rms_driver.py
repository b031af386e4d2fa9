"""The search driver and its report on stand-in trials (hand-set REL / latency / size, real files and cache):
step sequencing, infeasible steps marked and continued, experts without training, caching, retries."""

from __future__ import annotations

import base64
import json
import re
import sys

import pytest

import rtdepth.rms.search as search_mod
from rtdepth.rms import TrialStore, load_search_config, run_search
from rtdepth.rms.report import MATPLOTLIB_NOTE, write_report

# hand-set figures of the stand-in trials
REL = {("speed_050", "ori", "sig"): 0.30, ("speed_050", "ori", "berhu"): 0.32,
       ("speed_050", "ori+flip", "sig"): 0.25, ("speed_050", "ori+flip", "berhu"): 0.27,
       ("speed_96x128", "ori", "sig"): 0.12, ("speed_96x128", "ori", "berhu"): 0.13,
       ("speed_96x128", "ori+flip", "sig"): 0.10, ("speed_96x128", "ori+flip", "berhu"): 0.11,
       ("fastdepth", None, None): 0.20}
LAT = {"speed_050": 5.0, "speed_96x128": 20.0, "fastdepth": 8.0, "fp32": 20.0, "fp16": 19.0, "prune:0.5": 18.0,
       "int8": 4.0}
SCHEME = {"fp32": (0.0, 10_000_000), "fp16": (0.001, 5_000_000), "prune:0.5": (0.2, 4_000_000),
          "int8": (0.01, 2_500_000)}
FAIL_ONCE: set[str] = set()


def fake_run_job(job):
    """A stand-in for rtdepth.rms.jobs.run_job with the same storage protocol and hand-set figures."""
    from rtdepth.deploy.artifact import write_artifact
    from rtdepth.models import create_model

    store = TrialStore(job["trials_root"])
    h, spec = job["hash"], job["spec"]
    tdir = store.begin(h, spec)
    kind = spec["kind"]
    if kind == "train":
        name = spec["model"]["name"]
        out = {"rel": REL[(name, spec["recipe"], spec["loss"]["name"])], "size_bytes": 10_000_000, "key": name,
               "model": "model"}
    elif kind == "eval":
        out = {"rel": REL[(spec["model"]["name"], None, None)], "size_bytes": 99_000_000,
               "key": spec["model"]["name"], "model": "model"}
    elif kind == "compress":
        if spec["scheme"] in FAIL_ONCE:
            FAIL_ONCE.discard(spec["scheme"])
            return store.fail(h, "RuntimeError: flaky")
        parent = store.load(spec["parent"])
        d_rel, size = SCHEME[spec["scheme"]]
        m = create_model("speed_050", input_size=(64, 64))
        m.save_pretrained(tdir / "artifact" / "model")
        write_artifact(tdir / "artifact", format="torch", scheme=spec["scheme"], model=m)
        out = {"rel": parent["rel"] + d_rel, "size_bytes": size, "key": spec["scheme"], "artifact": "artifact",
               "format": "torch"}
    else:
        parent = store.load(spec["parent"])
        out = {"latency_ms": LAT[parent["key"]], "latency": {"p50": LAT[parent["key"]], "p90": LAT[parent["key"]] + 1},
               "backend": spec["target"]["backend"], "threads": spec["target"]["threads"]}
    return store.save(h, {"kind": kind, "status": "ok", **out, "time_s": 0.0})


CANDIDATES = ("[{name: speed_050, options: {input_size: [64, 64]}}, {name: speed_96x128},"
              " {name: fastdepth, train: false, options: {input_size: [64, 64]}}]")


def _cfg(*overrides):
    return load_search_config(preset="micro", overrides=[
        f"candidates={CANDIDATES}", "recipes=[ori, ori+flip]", "losses=[sig, berhu]",
        "schemes=[fp32, fp16, prune:0.5, int8]", "budgets={gamma: 0.15, tau_ms: 19.5, size_mb: 8}", *overrides])


@pytest.fixture()
def fake(monkeypatch):
    monkeypatch.setattr(search_mod, "run_job", fake_run_job)
    FAIL_ONCE.clear()


def test_three_steps_choose_by_eqs_3_to_5(fake, tmp_path):
    res = run_search(_cfg(), tmp_path / "s", progress=False)
    s1, s2, s3 = (res["steps"][k] for k in "123")
    # step 1: speed_96x128 is the only one with REL <= 0.15; the faster speed_050 and fastdepth fail gamma
    assert s1["selection"]["chosen"] == next(r["hash"] for r in s1["trials"] if r["label"] == "speed_96x128")
    assert [r["checks"]["rel<=gamma"] for r in s1["trials"]] == [False, True, False]
    assert [r["latency_ms"] for r in s1["trials"]] == [5.0, 20.0, 8.0]
    # step 2: the B* grid only, 2 recipes x 2 losses; ori+flip with sig has the lowest REL
    assert {r["model"] for r in s2["trials"]} == {"speed_96x128"} and len(s2["trials"]) == 4
    assert res["choice"]["D*"] == "ori+flip" and res["choice"]["L*"] == "sig"
    # the Ori./SigL cell of step 2 is step 1's trial itself (scratch init: same configuration)
    assert next(r["hash"] for r in s2["trials"] if (r["recipe"], r["loss"]) == ("ori", "sig")) == \
        s1["selection"]["chosen"]
    # step 3: fp32 breaks tau (20 > 19.5) and size (10 > 8 MB); prune:0.5 breaks gamma; int8 is the smallest
    checks = {r["scheme"]: r["checks"] for r in s3["trials"]}
    assert checks["fp32"] == {"rel<=gamma": True, "latency<=tau": False, "size<=budget": False}
    assert checks["prune:0.5"]["rel<=gamma"] is False
    assert res["choice"]["Q*"] == "int8" and res["choice"]["feasible"] and res["choice"]["rel"] == pytest.approx(0.11)
    assert all(r["parent"] is None for r in s2["trials"])
    assert s3["parent"] == s2["selection"]["chosen"]
    # files
    out = tmp_path / "s"
    assert json.loads((out / "result.json").read_text())["choice"] == res["choice"]
    assert (out / "final" / "artifact.json").is_file() and (out / "search.yaml").is_file()
    from rtdepth.deploy import load_runtime

    assert load_runtime(out / "final").input_size == (64, 64)


def test_infeasible_steps_continue_marked_and_never_relax(fake, tmp_path):
    res = run_search(_cfg("budgets={gamma: 0.05, tau_ms: 1.0, size_mb: null}"), tmp_path / "s", progress=False)
    ch = res["choice"]
    assert ch["feasible"] is False and ch["infeasible_steps"] == ["step 1", "step 3"]
    s1 = res["steps"]["1"]["selection"]
    assert s1["rule"] == "fallback: lowest REL" and not s1["feasible"]  # speed_96x128 (0.12) has the lowest REL
    assert ch["B*"] == "speed_96x128"
    s3 = res["steps"]["3"]["selection"]
    # nothing meets tau = 1 ms: the lowest REL of all (fp32, 0.10), violating gamma and tau
    assert ch["Q*"] == "fp32" and s3["rule"] == "fallback: lowest REL"
    assert s3["violated"] == ["rel<=gamma", "latency<=tau"]
    assert res["budgets"] == {"gamma": 0.05, "tau_ms": 1.0, "size_mb": None}  # as configured, not relaxed
    md = (tmp_path / "s" / "report.md").read_text()
    assert "INFEASIBLE" in md and "NO (step 1, step 3)" in md


def test_an_expert_without_training_skips_step2(fake, tmp_path):
    res = run_search(_cfg("budgets={gamma: 0.25, tau_ms: 100, size_mb: null}",
                          "candidates=[{name: speed_96x128}, {name: fastdepth, train: false, options: {input_size: [64, 64]}}]"),
                     tmp_path / "s", progress=False)
    s1 = res["steps"]["1"]
    assert res["choice"]["B*"] == "fastdepth"  # 8 ms < 20 ms, REL 0.20 <= 0.25
    spec = json.loads((tmp_path / "s" / "trials" / s1["selection"]["chosen"] / "spec.json").read_text())
    assert spec["kind"] == "eval" and spec["align"] is None
    s2 = res["steps"]["2"]
    assert s2["skipped"] and s2["trials"] == [] and "skipped" in s2["selection"]["message"]
    assert res["choice"]["D*"] is None and res["choice"]["L*"] is None
    assert res["steps"]["3"]["parent"] == s1["selection"]["chosen"]  # W* = the expert's own weights


def test_step2_on_all_candidates_fills_table3_but_chooses_for_bstar(fake, tmp_path):
    res = run_search(_cfg("step2_models=all"), tmp_path / "s", progress=False)
    s2 = res["steps"]["2"]
    assert set(s2["grid"]) == {"speed_050", "speed_96x128"}  # the trainable candidates
    assert s2["grid"]["speed_050"]["ori+flip"]["berhu"] == 0.27
    assert res["choice"]["D*"] == "ori+flip"
    chosen = next(r for r in s2["trials"] if r["hash"] == s2["selection"]["chosen"])
    assert chosen["model"] == "speed_96x128"
    md = (tmp_path / "s" / "report.md").read_text()
    assert "| augmentation | speed_050 sig | speed_050 berhu | speed_96x128 sig | speed_96x128 berhu |" in md


def test_rerun_skips_finished_trials_and_retries_failed_ones(fake, tmp_path):
    FAIL_ONCE.add("fp16")
    out = tmp_path / "s"
    first = run_search(_cfg(), out, progress=False)
    fp16 = next(r for r in first["steps"]["3"]["trials"] if r["scheme"] == "fp16")
    assert fp16["status"] == "failed" and "flaky" in fp16["error"] and first["trials"]["failed"] == 1
    store = TrialStore(out / "trials")
    before = {h.name: store.attempts(h.name) for h in (out / "trials").iterdir()}
    second = run_search(_cfg(), out, progress=False)
    after = {h.name: store.attempts(h.name) for h in (out / "trials").iterdir()}
    retried = [h for h in before if after[h] != before[h]]
    assert retried == [fp16["hash"]] and after[fp16["hash"]] == 2  # only the failed trial ran again
    assert second["trials"]["run"] == 2  # the retried compression and its (new) latency measurement
    assert second["choice"] == first["choice"]
    third = run_search(_cfg(), out, progress=False)
    assert third["trials"]["run"] == 0 and third["trials"]["failed"] == 0
    assert {h.name: store.attempts(h.name) for h in (out / "trials").iterdir()} == after


def test_a_second_driver_on_the_same_folder_is_refused(fake, tmp_path):
    from rtdepth.rms.search import LOCK_NAME, SearchError, _lock

    out = tmp_path / "s"
    out.mkdir()
    (out / LOCK_NAME).write_text("1")  # pid 1 is alive
    with pytest.raises(SearchError, match="another search .pid 1. is running"):
        run_search(_cfg(), out, progress=False)
    (out / LOCK_NAME).write_text("999999999")  # a dead pid: a killed search's lock is taken over
    lock = _lock(out)
    assert lock.read_text() == str(__import__("os").getpid())


# --- the report -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "s"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(search_mod, "run_job", fake_run_job)
        return run_search(_cfg(), out, progress=False), out


def test_report_tables_follow_the_papers(result):
    res, out = result
    md = (out / "report.md").read_text()
    # Table 4 form: one row per base model with REL, latency, size; the chosen one in bold
    assert re.search(r"\| \*\*speed_96x128\*\* \| \*\*train\*\* \| \*\*0\.1200\*\* \| \*\*20\.00\*\*", md)
    assert "| fastdepth | as is | 0.2000 | 8.00 |" in md
    # Table 3 form: recipes as rows, losses as columns, D*/L* marked
    assert "| augmentation | sig | berhu |" in md and "| ori+flip | 0.1000 * | 0.1100 |" in md
    # Table 5 form: REL / size / latency per scheme with the constraints
    assert "| **int8** | **0.1100** | **2.500** | **4.00** |" in md
    assert "| fp32 | 0.1000 | 10.000 | 20.00 | torch | torch | yes | NO | NO | ok |" in md
    for name in ("rel_latency.png", "recipe_loss.png", "compression.png"):
        assert f"(plots/{name})" in md and (out / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_html_report_is_self_contained(result):
    res, out = result
    html = (out / "report.html").read_text()
    srcs = re.findall(r'\bsrc="([^"]*)"', html)
    assert len(srcs) == 3 and all(s.startswith("data:image/png;base64,") for s in srcs)
    for s in srcs:
        assert base64.b64decode(s.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert not re.search(r'\bhref=|<link|<script|url\(|@import', html)
    assert "<table>" in html and 'class="chosen"' in html and "speed_96x128" in html


def test_report_without_matplotlib_says_so(result, monkeypatch):
    res, out = result
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    target = out / "nomat"
    written = write_report(res, target)
    assert set(written) == {"report.md", "report.html"}
    assert MATPLOTLIB_NOTE in (target / "report.md").read_text()
    html = (target / "report.html").read_text()
    assert "rtdepth[viz]" in html and "data:image/png" not in html


class ThreadExecutor:
    """An executor with two slots (threads): the driver's parallel path (submit all, collect as they finish)."""

    name, slots = "threads", 2

    def __init__(self):
        from concurrent.futures import ThreadPoolExecutor

        self.pool, self.submitted = ThreadPoolExecutor(2), 0

    def submit(self, fn, *args):
        self.submitted += 1
        return self.pool.submit(fn, *args)

    def shutdown(self):
        self.pool.shutdown()


def test_parallel_executor_gives_the_same_result(fake, tmp_path, result):
    ref, _ = result
    ex = ThreadExecutor()
    res = run_search(_cfg(), tmp_path / "par", executor=ex, progress=False)
    ex.shutdown()
    assert res["choice"] == ref["choice"]
    # 3 base models, 3 new step-2 cells, 4 schemes went to the executor; latencies were measured in the driver
    assert ex.submitted == 3 + 3 + 4
    assert res["trials"] == {"run": 3 + 3 + 4 + 3 + 4, "cached": 1, "failed": 0}
