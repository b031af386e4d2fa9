"""One metric scale per map (``agents/scale.py``) and the segment rule's hysteresis (``agents/plan.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from rtdepth.agents.plan import Plan, SegmentRule
from rtdepth.agents.scale import MapScale
from rtdepth.route import RouteDecision


def _decision(expert: str, scale: float) -> RouteDecision:
    return RouteDecision(expert, {"a": 0, "b": 1}[expert], scale, [])


BASE = {"a": np.full((4, 5), 2.0), "b": np.full((4, 5), 8.0)}  # expert b's raw depth is 4× expert a's


def _depth_of(name: str, scale: float) -> np.ndarray:
    return BASE[name] * scale


def test_the_first_decision_fixes_the_scale_and_a_new_expert_is_tied_to_the_map():
    ms = MapScale(window=3, tolerance=0.3)
    d = ms.apply(_decision("a", 1.5), _depth_of, frame=0)
    assert d.scale == pytest.approx(1.5)  # the map's depth: 2.0 · 1.5 = 3.0 m
    d = ms.apply(_decision("a", 0.7), _depth_of, frame=30)  # the router changes its mind: the map does not
    assert d.scale == pytest.approx(1.5)
    d = ms.apply(_decision("b", 2.0), _depth_of, frame=60)  # another expert: tied so that its depth is 3.0 m too
    assert d.scale == pytest.approx(3.0 / 8.0)
    assert float(np.median(_depth_of("b", d.scale))) == pytest.approx(3.0)
    assert ms.changes == []


def test_a_restoration_change_is_tied_to_the_map_like_an_expert_change():
    """The same expert on the restored frame sees another image, so its raw depth differs (here 2.5 m against
    2.0 m): a new restoration is a new depth key, tied so the map's depth stays 3.0 m; a known key keeps its scale."""
    from rtdepth.agents.scale import depth_key, split_key

    raw = {"a": 2.0, "a+haze/auto": 2.5, "a+low_light/auto": 4.0}
    calls = []

    def depth_of(key, scale):
        calls.append(key)
        return np.full((4, 5), raw[key] * scale)

    ms = MapScale(window=3, tolerance=0.3)
    assert ms.apply(_decision("a", 1.5), depth_of, 0, key="a").scale == pytest.approx(1.5)
    haze = depth_key("a", ("haze", "auto"))
    assert haze == "a+haze/auto" and split_key(haze) == ("a", ("haze", "auto")) and split_key("a") == ("a", None)
    low = depth_key("a", ("low_light", "auto"))
    assert ms.apply(_decision("a", 1.5), depth_of, 5, key=low).scale == pytest.approx(3.0 / 4.0)
    calls.clear()
    d = ms.apply(_decision("a", 1.5), depth_of, 10, key=haze)  # the router's 1.5 would give 3.75 m
    # tied to the expert on the camera's frame, not to the current plan's (low-light) restoration
    assert d.scale == pytest.approx(3.0 / 2.5) and calls == ["a", haze]
    assert ms.current == haze and ms.apply(_decision("a", 1.5), depth_of, 20, key="a").scale == pytest.approx(1.5)
    assert len(calls) == 2 and ms.changes == []  # a known key is not tied again
    assert ms.evidence == [1.0, 1.0]  # only the decisions on the camera's frame are evidence


def test_the_map_rescales_only_on_sustained_evidence():
    ms = MapScale(window=3, tolerance=0.3)
    ms.apply(_decision("a", 1.0), _depth_of, frame=0)
    ms.apply(_decision("a", 2.0), _depth_of, frame=1)  # evidence ×2, ×1: median of (1, 2) not yet a window
    assert ms.scales["a"] == pytest.approx(1.0)
    ms.apply(_decision("a", 2.0), _depth_of, frame=2)  # window (1, 2, 2): median 2 > 1.3 → rescale ×2
    assert ms.scales["a"] == pytest.approx(2.0) and len(ms.changes) == 1 and ms.changes[0]["frame"] == 2
    assert ms.evidence == []
    # one outlier among agreeing decisions changes nothing
    for s in (2.0, 5.0, 2.1):
        ms.apply(_decision("a", s), _depth_of)
    assert ms.scales["a"] == pytest.approx(2.0) and len(ms.changes) == 1


def test_tie_ratio_uses_pixels_valid_in_both():
    ref = np.array([[2.0, 0.0, 4.0]])
    cand = np.array([[1.0, 3.0, np.nan]])
    assert MapScale.tie_ratio(ref, cand) == pytest.approx(2.0)
    assert MapScale.tie_ratio(np.zeros((2, 2)), np.ones((2, 2))) is None
    with pytest.raises(ValueError, match="window"):
        MapScale(window=0)


def test_a_quality_change_must_hold_before_a_decision():
    rule = SegmentRule(every=0, hold=3)
    plan = Plan(None, "none", "a", 1.0, "clean")
    seq = ["haze", "clean", "haze", "haze", "haze", "haze"]
    reasons = [rule.reason(plan, q, i) for i, q in enumerate(seq)]
    assert reasons == [None, None, None, None, "quality clean→haze", None]
    assert SegmentRule(hold=1).reason(plan, "haze", 0) == "quality clean→haze"


def test_a_falling_inlier_ratio_asks_for_a_decision_and_a_decision_restarts_the_reference():
    rule = SegmentRule(every=0, hold=1, window=3, inlier_drop=0.6)
    plan = Plan(None, "none", "a", 1.0, "clean")
    rule.track(True, 0, 0)  # the first frame: no matches, no ratio
    for inl in (80, 90, 70):  # reference: ratios 0.8, 0.9, 0.7 → median 0.8
        rule.track(True, inl, 100)
    assert rule.degraded() is None
    for inl, matches in ((300, 600), (50, 100), (40, 100)):  # 0.5, 0.5, 0.4 → median 0.5 ≥ 0.6 · 0.8 = 0.48
        rule.track(True, inl, matches)
    assert rule.reason(plan, "clean", 7) is None
    rule.track(True, 10, 100)  # the last three: 0.5, 0.4, 0.1 → median 0.4 < 0.48
    assert rule.degraded() == (0.8, 0.4)
    assert rule.reason(plan, "clean", 8) == "tracking degraded: inlier ratio 0.80 → 0.40"
    rule.track(True, 10, 100)  # after the decision the plan's own frames are the new reference
    assert rule.degraded() is None and rule.reason(plan, "clean", 9) is None
    rule.track(False, 10, 100)  # a lost frame has no ratio
    assert rule._ref == [0.1]
    assert SegmentRule(inlier_drop=0.0, window=1).degraded() is None
    with pytest.raises(ValueError, match="inlier_drop"):
        SegmentRule(inlier_drop=1.0)


def test_mild_jpeg_is_clean_and_lost_tracking_asks_for_a_decision():
    rule = SegmentRule(every=0, hold=1, lost=2, mild_jpeg=2)
    assert rule.quality_class("jpeg", 1) == "clean" and rule.quality_class("jpeg", 2) == "clean"
    assert rule.quality_class("jpeg", 3) == "jpeg" and rule.quality_class("haze", 1) == "haze"
    plan = Plan(None, "none", "a", 1.0, "clean")
    rule.track(False)
    assert rule.reason(plan, "clean", 1) is None
    rule.track(False)
    assert rule.reason(plan, "clean", 2) == "tracking lost for 2 frames"
    assert rule.reason(plan, "clean", 3) is None  # the count restarts after the decision
    rule.track(True)
    rule.track(False)
    assert rule.reason(plan, "clean", 4) is None


class _Switcher:
    """A stand-in team whose decisions re-decide the plan as a policy may on a new frame: at frame 6 the router's
    scale comes out ×1.8, at frame 12 ×0.6 (on clean real frames the shipped routers' scale moves ×0.5 … ×2.3)."""

    backend = "scripted"

    def __init__(self, router):
        self.router = router

    def decide(self, ctx, reason):
        from rtdepth.agents.tools import estimate_depth, vo_step

        i = ctx.frame.index
        factor = 1.0 if i < 6 else 1.8 if i < 12 else 0.6
        real = self.router.decide

        def decide(x):
            d = real(x)[0]
            return [RouteDecision(d.expert, d.index, d.scale * factor, d.probs)]

        self.router.decide = decide
        try:
            estimate_depth(ctx, i, "auto")
        finally:
            self.router.decide = real
        if ctx.slam is not None:
            vo_step(ctx, i)
        return Plan(None, "none", ctx.decision.expert, ctx.decision.scale, "clean", backend="scripted", frame=i)


@pytest.mark.slow
def test_re_deciding_mid_sequence_keeps_the_ate_and_depth_of_a_fixed_plan(tmp_path):
    """Rendered sequence, odometry on routed depth: a plan re-decided at frames 6 and 12 with other router scales
    keeps the ATE within 5 % of the fixed plan's and the same depth error, because the map keeps one scale;
    without it (the router's scale per decision) the depth error jumps from the first re-decision on."""
    from rtdepth.agents.pipeline import Perceiver
    from rtdepth.agents.run import _finish_slam
    from rtdepth.agents.trace import TraceWriter
    from rtdepth.data.synthetic import render_dataset
    from rtdepth.route import load_router
    from rtdepth.slam import SlamConfig, SlamRunner
    from rtdepth.slam.sequence import open_sequence

    root = tmp_path / "seq"
    render_dataset(root, scene="indoor", sequences=1, frames=18, size=(192, 256), seed=3)
    router = load_router("router_indoor_outdoor")

    def run(team, fixed, map_scale=True):
        seq = open_sequence(root)
        runner = SlamRunner(seq.K, seq.size, None, SlamConfig(map="none", eval_every=0),
                            depth_range=seq.depth_range)
        kw = {} if map_scale else {"map_scale": None}
        p = Perceiver(router, team, TraceWriter(), SegmentRule(every=6, hold=1, lost=10**6), slam=runner,
                      fixed=fixed, **kw)
        for f in seq:
            p.process(f)
        m, why = _finish_slam(runner, tmp_path / f"slam{id(p)}", "seq")
        assert why is None, why
        rel = float(np.mean([r.depth["abs_rel"] for r in p.records[6:]]))
        return m["errors"]["ate_se3"]["rmse"], rel, p

    fixed, rel_fixed, _ = run(None, "indoor")
    kept, rel_kept, p = run(_Switcher(router), None)
    assert [r.decision for r in p.records if r.decision] == ["start", "every 6", "every 6"]
    assert abs(kept - fixed) <= 0.05 * fixed, (kept, fixed)
    assert rel_kept == pytest.approx(rel_fixed, abs=0.01)
    moved, rel_moved, _ = run(_Switcher(router), None, map_scale=False)
    assert rel_moved > rel_fixed + 0.2, (moved, fixed, rel_moved)
