"""The three RMS selections (Eqs. 3-5) on hand-made trial figures: choices, ties, failures, infeasibility."""

from __future__ import annotations

import math

import pytest

from rtdepth.rms.steps import Option, pareto_front, select_base, select_compression, select_recipe


def _base(*rows):
    return [Option(id=f"b{i}", label=label, rel=rel, latency_ms=lat, size_bytes=1, order=i)
            for i, (label, rel, lat) in enumerate(rows)]


# --- step 1 (Eq. 3) -----------------------------------------------------------------------------------------
def test_step1_picks_the_fastest_model_within_gamma():
    # the paper's Tables 3-4: only IEBins meets gamma = 0.05, although MonoDepth is faster
    opts = _base(("MonoDepth", 0.0685, 24.0), ("DepthFormer", 0.0528, 114.0), ("IEBins", 0.0480, 93.3))
    sel = select_base(opts, gamma=0.05, tau_ms=100.0)
    assert sel.chosen == "b2" and sel.feasible and sel.rule == "eq3"
    assert sel.checks["b0"]["rel<=gamma"] is False and sel.checks["b2"]["rel<=gamma"] is True
    assert sel.checks["b1"]["latency<=tau (info)"] is False  # recorded, but not a constraint of Eq. 3
    # with a looser gamma the faster MonoDepth wins
    assert select_base(opts, gamma=0.07).chosen == "b0"


def test_step1_ignores_tau_and_prefers_latency_over_rel():
    opts = _base(("slow-accurate", 0.01, 500.0), ("fast", 0.049, 5.0))
    sel = select_base(opts, gamma=0.05, tau_ms=1.0)  # both violate tau: irrelevant in step 1
    assert sel.chosen == "b1" and sel.feasible


def test_step1_ties_break_by_rel_then_order():
    opts = _base(("a", 0.04, 10.0), ("b", 0.03, 10.0), ("c", 0.03, 10.0))
    assert select_base(opts, gamma=0.05).chosen == "b1"


def test_step1_infeasible_falls_back_to_lowest_rel_and_never_relaxes_gamma():
    opts = _base(("fast", 0.30, 5.0), ("slow", 0.20, 50.0), ("mid", 0.25, 20.0))
    sel = select_base(opts, gamma=0.05)
    assert sel.chosen == "b1" and sel.feasible is False
    assert sel.rule == "fallback: lowest REL" and sel.violated == ["rel<=gamma"]
    assert "INFEASIBLE" in sel.message and "not relaxed" in sel.message and "0.05" in sel.message
    assert all(c["rel<=gamma"] is False for c in sel.checks.values())


def test_step1_failed_and_nan_trials_are_never_chosen():
    opts = [Option("ok", "ok", 0.04, 30.0), Option("failed", "failed", 0.01, 1.0, status="failed"),
            Option("nan", "nan", math.nan, 1.0), Option("nolat", "nolat", 0.01, None)]
    sel = select_base(opts, gamma=0.05)
    assert sel.chosen == "ok" and sorted(sel.excluded) == ["failed", "nan", "nolat"]
    none = select_base(opts[1:], gamma=0.05)
    assert none.chosen is None and none.feasible is False and "nothing to choose" in none.message


def test_selection_refuses_duplicate_ids_and_bad_gamma():
    with pytest.raises(ValueError, match="unique"):
        select_base([Option("x", "a", 0.1, 1.0), Option("x", "b", 0.1, 1.0)], gamma=0.5)
    with pytest.raises(ValueError, match="gamma"):
        select_base([Option("x", "a", 0.1, 1.0)], gamma=0.0)


# --- step 2 (Eq. 4) -----------------------------------------------------------------------------------------
def test_step2_picks_lowest_rel_with_order_tiebreak():
    # IEBins column of Table 3 (a few rows): Ori+Flip+Mask+CF with SigL is the best, 0.0461
    rows = [("ori/SigL", 0.0480), ("ori/BerhuL", 0.0487), ("ori+flip+mask/SigL", 0.0468),
            ("ori+flip+mask+cutflip/SigL", 0.0461), ("ori+flip+mask+cutflip/BerhuL", 0.0469)]
    opts = [Option(f"r{i}", label, rel, order=i) for i, (label, rel) in enumerate(rows)]
    sel = select_recipe(opts, gamma=0.05)
    assert sel.chosen == "r3" and sel.feasible and sel.rule == "eq4"
    tie = [Option("first", "a", 0.05, order=0), Option("second", "b", 0.05, order=1)]
    assert select_recipe(tie).chosen == "first"


def test_step2_notes_but_does_not_enforce_gamma():
    sel = select_recipe([Option("a", "a", 0.3), Option("b", "b", 0.2, order=1)], gamma=0.1)
    assert sel.chosen == "b" and sel.feasible  # Eq. 4 has no constraint
    assert sel.checks["b"]["rel<=gamma (info)"] is False and "above gamma" in sel.message


# --- step 3 (Eq. 5) -----------------------------------------------------------------------------------------
def _schemes(*rows):
    return [Option(f"q{i}", name, rel, lat, size, order=i) for i, (name, rel, size, lat) in enumerate(rows)]


def test_step3_picks_smallest_artifact_within_both_budgets():
    # Table 5 (sizes in bytes here): FP16 is the smallest artifact meeting gamma and tau
    opts = _schemes(("fp32", 0.0462, 3_300_000_000, 93.3), ("fp16", 0.0463, 540_000_000, 93.8),
                    ("prune:0.05", 0.0463, 3_150_000_000, 96.6), ("prune:0.15", 0.0511, 2_820_000_000, 96.1),
                    ("prune:0.1+fp16", 0.0483, 610_000_000, 95.9))
    sel = select_compression(opts, gamma=0.05, tau_ms=100.0)
    assert sel.chosen == "q1" and sel.feasible and sel.rule == "eq5"
    assert sel.checks["q3"] == {"rel<=gamma": False, "latency<=tau": True, "size<=budget": None}
    # tau = 93.5 ms leaves only FP32 (93.3 ms)
    assert select_compression(opts, gamma=0.05, tau_ms=93.5).chosen == "q0"


def test_step3_size_budget_and_ties():
    opts = _schemes(("a", 0.04, 2_000_000, 10.0), ("b", 0.03, 2_000_000, 10.0), ("c", 0.03, 2_000_000, 9.0),
                    ("d", 0.01, 30_000_000, 1.0))
    sel = select_compression(opts, gamma=0.05, tau_ms=20.0, size_mb=10.0)
    assert sel.chosen == "q2"  # equal size: lower REL (b, c), then lower latency (c)
    assert sel.checks["q3"]["size<=budget"] is False


def test_step3_infeasible_prefers_deployable_lowest_rel():
    # nothing meets gamma; among those within tau and size, the lowest REL; violations named
    opts = _schemes(("small-bad", 0.30, 1_000_000, 10.0), ("big-good", 0.06, 9_000_000, 12.0),
                    ("too-slow", 0.01, 1_000_000, 500.0))
    sel = select_compression(opts, gamma=0.05, tau_ms=100.0, size_mb=50.0)
    assert sel.chosen == "q1" and not sel.feasible
    assert sel.rule == "fallback: lowest REL within the latency and size budgets"
    assert sel.violated == ["rel<=gamma"] and "not relaxed" in sel.message and "INFEASIBLE" in sel.message


def test_step3_infeasible_everywhere_takes_lowest_rel_and_names_violations():
    opts = _schemes(("a", 0.30, 1_000_000, 300.0), ("b", 0.20, 2_000_000, 400.0))
    sel = select_compression(opts, gamma=0.05, tau_ms=100.0)
    assert sel.chosen == "q1" and not sel.feasible and sel.rule == "fallback: lowest REL"
    assert sel.violated == ["rel<=gamma", "latency<=tau"]


def test_step3_no_tau_means_no_latency_budget():
    opts = _schemes(("a", 0.04, 5, 1e6), ("b", 0.04, 9, 1.0))
    sel = select_compression(opts, gamma=0.05, tau_ms=None)
    assert sel.chosen == "q0" and sel.feasible and sel.checks["q0"]["latency<=tau"] is None


def test_pareto_front():
    pts = [(10.0, 0.5), (20.0, 0.3), (15.0, 0.6), (30.0, 0.3), (5.0, 0.9), (float("nan"), 0.1)]
    # (15, .6) is dominated by (10, .5); (30, .3) by (20, .3); NaN ignored
    assert pareto_front(pts) == [4, 0, 1]
