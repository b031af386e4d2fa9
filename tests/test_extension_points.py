"""The layers' extension points: a dummy degradation kind and a dummy agent tool, each registered in its one
place (``rtdepth.perception.register_kind``, ``rtdepth.agents.toolbox.register_tool``), are seen everywhere
that lists or dispatches kinds and tools."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest
from typer.testing import CliRunner

import rtdepth.perception as P
from rtdepth.cli import app
from rtdepth.data.io import read_rgb, write_rgb
from rtdepth.perception import DegradationKind, QualityReport, SeverityRule, degrade, restore
from rtdepth.perception.classical import ClassicalAssessor
from rtdepth.perception.registry import registered
from rtdepth.perception.report import one_hot
from rtdepth.perception.restoration import auto_method
from rtdepth.perception.vlm import prompt

runner = CliRunner()


def _fade(x: np.ndarray, p: dict, rng: np.random.Generator, depth) -> np.ndarray:
    """``y = (1 − a)·x + a/2``: a grey veil of strength ``a`` (exactly invertible)."""
    return ((1 - p["a"]) * x + p["a"] / 2).astype(np.float32)


def _unfade(x: np.ndarray, report: QualityReport) -> np.ndarray:
    a = P.severity_table()["fade"][report.severity - 1]["a"]
    return ((x - a / 2) / (1 - a)).astype(np.float32)


FADE = DegradationKind("fade", "a grey veil", tuple({"a": a} for a in (0.1, 0.2, 0.3, 0.4, 0.5)),
                       apply=_fade, restore=_unfade, detect=lambda f: f["lum_mean"] > 10.0, priority=5,
                       severity=SeverityRule("lum_mean", (11.0, 12.0, 13.0, 14.0)))


def _image(h: int = 16, w: int = 20) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    return np.stack([xx / w, yy / h, (xx + yy) / (h + w)], -1).astype(np.float32)


def test_a_registered_kind_is_seen_by_the_lists_degrade_restore_and_reports():
    x = _image()
    with registered(FADE):
        assert P.kind_names()[-1] == "fade" and "fade" in P.DEGRADATIONS and "fade" in P.LABELS
        assert P.SEVERITY_TABLE["fade"][2] == {"a": 0.3}
        y = degrade(x, "fade", 3, seed=0)
        np.testing.assert_allclose(y, 0.7 * x + 0.15, atol=1e-6)  # by hand
        report = QualityReport(0.4, one_hot("fade"), "fade", 3, "oracle")
        assert set(report.probs) == set(P.LABELS)
        np.testing.assert_allclose(restore(y, report, method="classical"), x, atol=1e-5)  # the record's restorer
        assert auto_method("fade") == "classical"  # not in perception_auto.json: the record's default
        np.testing.assert_allclose(restore(y, report, method="auto"), x, atol=1e-5)
        assert "fade" in prompt()
    assert "fade" not in P.kind_names() and "fade" not in P.LABELS
    with pytest.raises(ValueError, match="unknown degradation 'fade'"):
        degrade(x, "fade", 3, seed=0)
    with pytest.raises(ValueError, match="primary must be one of"):
        QualityReport(0.4, one_hot("noise"), "fade", 3, "oracle")


def test_a_registered_kind_joins_the_classical_decision_list_by_priority():
    x = _image()
    assert ClassicalAssessor()(x).primary != "fade"
    loud = DegradationKind("loud", "always detected", FADE.severities, apply=_fade, restore=_unfade,
                           detect=lambda f: True, priority=0, severity=SeverityRule("lum_mean", (0.1, 0.2, 0.3, 0.9)))
    with registered(loud):
        r = ClassicalAssessor()(x)
        assert r.primary == "loud" and r.severity == 1 + sum(r.details["lum_mean"] > t for t in (0.1, 0.2, 0.3, 0.9))


def test_a_registered_kind_is_a_cli_choice(tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    x = _image(24, 32)
    write_rgb(src / "a.png", np.round(x * 255).astype(np.uint8))
    with registered(FADE):
        r = runner.invoke(app, ["degrade", str(src), "--kind", "fade", "--severity", "2", "--out", str(tmp_path / "o"),
                                "--no-progress"])
        assert r.exit_code == 0, r.output
        got = read_rgb(tmp_path / "o" / "a.png").astype(np.float32) / 255
        want = np.round(np.round(x * 255) / 255 * 0.8 * 255 + 0.1 * 255) / 255
        np.testing.assert_allclose(got, want, atol=1.01 / 255)
        doc = json.loads((tmp_path / "o" / "degradations.json").read_text())
        assert doc["images"][0]["params"] == {"a": 0.2}
        bad = runner.invoke(app, ["degrade", str(src), "--kind", "fog", "--out", str(tmp_path / "b")])
        assert bad.exit_code == 2 and "fade" in bad.output
    r = runner.invoke(app, ["degrade", str(src), "--kind", "fade", "--out", str(tmp_path / "o2")])
    assert r.exit_code == 2 and "--kind must be one of" in r.output


def test_a_registered_kind_is_in_the_agents_schema_and_instructions():
    pytest.importorskip("agents")
    from rtdepth.agents.team import instructions
    from rtdepth.agents.toolbox import sdk_tools

    def enum() -> list[str]:
        return sdk_tools()["restore_image"].params_json_schema["properties"]["degradation"]["enum"]

    assert "fade" not in enum()
    with registered(FADE):
        assert enum() == list(P.kind_names()) and "fade" in enum()
        assert "fade" in instructions()["augmenter"]
    assert "fade" not in enum()


def test_a_registered_tool_is_offered_called_by_the_policy_and_invoked():
    pytest.importorskip("agents")
    from rtdepth.agents.history import History
    from rtdepth.agents.policy import EmbeddedPolicyModel, next_action
    from rtdepth.agents.team import build_agents
    from rtdepth.agents.toolbox import AgentTool, registered as tool_registered, sdk_tools

    calls = []

    def brightness(ctx, frame: int, channel: str = "all") -> dict:
        calls.append((frame, channel))
        return {"frame": frame, "mean": float(ctx.rgb.mean()), "channel": channel}

    tool = AgentTool(
        "brightness", brightness, "Mean brightness of the restored frame.",
        {"frame": {"description": "index of the current frame.", "type": "integer"},
         "channel": {"default": "all", "enum": ["all", "r", "g", "b"], "type": "string", "description": "which"}},
        "orchestrator", due=lambda h: ({"frame": int(h.request["frame"]), "channel": "all"}
                                       if h.done("estimate_depth") and not h.done("brightness") else None),
        thought=lambda h: "Check the brightness.")
    with tool_registered(tool):
        schema = sdk_tools()["brightness"].params_json_schema
        assert schema["required"] == ["frame", "channel"] and schema["properties"]["channel"]["enum"][1] == "r"
        orch = build_agents({r: EmbeddedPolicyModel(r) for r in ("orchestrator", "assessor", "augmenter", "estimator")},
                            slam=False)
        assert [t.name for t in orch.tools] == ["brightness"]
        assert sorted(t.name for a in orch.handoffs for t in a.tools) == ["assess_quality", "estimate_depth",
                                                                          "restore_image"]
        h = History(request={"frame": 4, "slam": False}, observations={
            "assess_quality": {"primary": "clean", "severity": 0},
            "estimate_depth": {"expert": "indoor", "scale": 1.0}})
        assert next_action("orchestrator", h)[1:] == ("brightness", {"frame": 4, "channel": "all"})
        h.observations["brightness"] = {"mean": 0.5}
        assert next_action("orchestrator", h)[1] is None  # then the plan

        class Ctx:
            context = type("FC", (), {"rgb": np.full((2, 2, 3), 0.25)})()

        out = asyncio.run(sdk_tools()["brightness"].on_invoke_tool(Ctx(), json.dumps({"frame": 4, "channel": "g"})))
        assert json.loads(out) == {"frame": 4, "mean": 0.25, "channel": "g"} and calls == [(4, "g")]
        assert "error" in json.loads(asyncio.run(sdk_tools()["brightness"].on_invoke_tool(Ctx(), "[1]")))
    assert "brightness" not in sdk_tools()


def test_a_name_is_registered_once_and_an_unknown_one_is_named():
    other = DegradationKind("noise", "a second noise", FADE.severities, apply=_fade, restore=_unfade)
    with pytest.raises(ValueError, match="degradation 'noise' registered twice"):
        P.register_kind(other)
    assert P.kind_names()[0] == "noise" and P.registry.get_kind("noise") is not other
    with pytest.raises(ValueError, match=r"unknown degradation 'fog'; choose one of \['noise', "):
        P.registry.get_kind("fog")
    with pytest.raises(ValueError, match="needs 5 severity rows"):
        DegradationKind("short", "too few rows", FADE.severities[:3], apply=_fade, restore=_unfade)
