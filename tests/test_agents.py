"""rtdepth.agents: the real OpenAI client and the Agents SDK against a scripted OpenAI-compatible HTTP server
on 127.0.0.1 (handoffs, a malformed call, an unknown tool, a timeout), the embedded policy, the trace, and
``rtdepth perceive`` offline on a rendered and on a real sequence."""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from rtdepth.agents import (FrameContext, Perceiver, Plan, SegmentRule, Team, TraceWriter, check_response,
                            next_action)
from rtdepth.agents.history import History
from rtdepth.perception import degrade
from rtdepth.perception.degradations import to_uint8

SEVEN_SCENES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" / "7scenes_400" / "data"


# -- a scripted OpenAI-compatible chat-completions server ---------------------------------------------
class Script:
    """Answers ``POST /v1/chat/completions`` with the next scripted step: ``(delay_s, tool name, arguments
    text, thought)``; ``name=None`` is a final text answer. Every request body is kept."""

    def __init__(self) -> None:
        self.steps: list[tuple[float, str | None, str, str]] = []
        self.requests: list[dict] = []
        self.lock = threading.Lock()

    def add(self, name: str | None, arguments: dict | str = "{}", thought: str = "", delay: float = 0.0):
        args = arguments if isinstance(arguments, str) else json.dumps(arguments)
        self.steps.append((delay, name, args, thought or f"next: {name}"))

    def answer(self, body: dict) -> tuple[float, dict]:
        with self.lock:
            self.requests.append(body)
            if not self.steps:
                return 0.0, _completion(None, "", "script exhausted")
            delay, name, args, thought = self.steps.pop(0)
        return delay, _completion(name, args, thought)


def _completion(name: str | None, args: str, thought: str) -> dict:
    msg: dict = {"role": "assistant", "content": thought}
    if name is not None:
        msg["tool_calls"] = [{"id": f"call_{time.perf_counter_ns()}", "type": "function",
                              "function": {"name": name, "arguments": args}}]
    return {"id": "chatcmpl-1", "object": "chat.completion", "created": 0, "model": "fake",
            "choices": [{"index": 0, "message": msg, "finish_reason": "tool_calls" if name else "stop"}],
            "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2}}


@pytest.fixture()
def server():
    script = Script()

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_POST(self):
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            if not self.path.endswith("/chat/completions"):
                self.send_error(404)
                return
            delay, resp = script.answer(body)
            time.sleep(delay)
            data = json.dumps(resp).encode()
            try:
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)
            except (BrokenPipeError, ConnectionResetError):
                pass  # the client gave up (the timeout test)

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    script.url = f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    yield script
    httpd.shutdown()
    httpd.server_close()


def script_decision(s: Script, frame: int, degraded: str | None, restore_args: dict | str | None = None,
                    answer: dict | None = None):
    """The tool calls the embedded policy makes, as an LLM would send them (handoffs included), and the final
    answer ``answer`` (the plan as JSON; ``None``: a sentence, which is not a plan)."""
    s.add("transfer_to_assessor", thought="assess first")
    s.add("assess_quality", {"frame": frame})
    s.add("transfer_to_orchestrator")
    if degraded:
        s.add("transfer_to_augmenter")
        s.add("restore_image", restore_args if restore_args is not None else
              {"frame": frame, "degradation": degraded, "method": "auto"})
        s.add("transfer_to_orchestrator")
    s.add("transfer_to_estimator")
    s.add("estimate_depth", {"frame": frame, "expert": "auto"})
    s.add("transfer_to_orchestrator")
    s.add(None, thought=json.dumps(answer) if answer is not None else "plan ready")


# -- frames ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> Path:
    from rtdepth.data.synthetic import render_dataset

    root = tmp_path_factory.mktemp("seq") / "indoor"
    render_dataset(root, scene="indoor", sequences=1, frames=6, size=(192, 256), seed=3)
    return root


def _low_light(frame):
    return dataclasses.replace(frame, rgb=to_uint8(degrade(frame.rgb, "low_light", 4, seed=frame.index)))


@pytest.fixture(scope="module")
def frames(rendered):
    """Six frames: clean, clean, low light, low light, clean, clean."""
    from rtdepth.slam.sequence import open_sequence

    return [_low_light(f) if f.index in (2, 3) else f for f in open_sequence(rendered)]


@pytest.fixture(scope="module")
def router():
    from rtdepth.route import load_router

    return load_router("router_indoor_outdoor")


def _run(router, frames, team, trace):
    p = Perceiver(router, team, trace, SegmentRule(every=0, hold=1))
    for f in frames:
        p.process(f)
    return p


@pytest.fixture(scope="module")
def embedded_run(router, frames):
    trace = TraceWriter()
    p = _run(router, frames, Team(trace), trace)
    return p, trace


def _tool_calls(trace, frame):
    return [(r["agent"], r["tool"], r["arguments"]) for r in trace.records if r["event"] == "tool"
            and r["frame"] == frame]


def _decisions(trace):
    return [r for r in trace.records if r["event"] == "decision"]


def _answer(decision: dict) -> dict:
    """The final answer that states a traced decision's plan."""
    return {k: decision["plan"][k] for k in ("restore", "method", "expert", "scale", "quality")}


# -- tests ----------------------------------------------------------------------------------------
def test_embedded_plan_switches_at_the_quality_changes(embedded_run):
    p, trace = embedded_run
    dec = _decisions(trace)
    assert [d["frame"] for d in dec] == [0, 2, 4]
    assert [d["reason"] for d in dec] == ["start", "quality clean→low_light", "quality low_light→clean"]
    plans = [d["plan"] for d in dec]
    assert [pl["restore"] for pl in plans] == [None, "low_light", None]
    # frames between decisions reuse the plan: frame 3 is restored as low light without an agent run
    assert p.records[3].decision is None and p.records[3].restored == "low_light"
    assert p.records[1].restored is None and p.records[5].restored is None
    assert _tool_calls(trace, 3) == []
    # the hand-offs of Fig. 1 in order, and each tool run by its agent with the frame's index
    order = [(r["event"], r.get("to") or r.get("tool")) for r in trace.records
             if r["frame"] == 2 and r["event"] in ("handoff", "tool")]
    assert order == [("handoff", "Assessor"), ("tool", "assess_quality"), ("handoff", "Orchestrator"),
                     ("handoff", "Augmenter"), ("tool", "restore_image"), ("handoff", "Orchestrator"),
                     ("handoff", "Estimator"), ("tool", "estimate_depth"), ("handoff", "Orchestrator")]
    assert _tool_calls(trace, 2)[1] == ("Augmenter", "restore_image",
                                        {"frame": 2, "degradation": "low_light", "method": "auto"})
    llm = [r for r in trace.records if r["event"] == "llm"]
    assert all(r["thought"] and r["backend"] == "embedded" and r["ms"] >= 0 for r in llm)
    s = p.summary()
    assert s["restorations_applied"] == {"low_light": 2} and s["fallbacks"] == 0
    assert s["ms_per_frame_median"]["with_decision"] is not None


def test_scripted_server_runs_the_tools_in_order_and_matches_the_embedded_plan(server, router, frames,
                                                                               embedded_run):
    emb = _decisions(embedded_run[1])
    for (frame, degraded), d in zip(((0, None), (2, "low_light"), (4, None)), emb):
        script_decision(server, frame, degraded, answer=_answer(d))
    trace = TraceWriter()
    team = Team(trace, llm=(server.url, "fake-llama"), timeout_s=10)
    p = _run(router, frames, team, trace)
    dec = _decisions(trace)
    assert [d["backend"] for d in dec] == ["llm:fake-llama"] * 3
    assert not [r for r in trace.records if r["event"] == "fallback"]
    assert len(server.steps) == 0 and len(server.requests) == 7 + 10 + 7
    emb = _decisions(embedded_run[1])
    assert [Plan(**d["plan"]).key() for d in dec] == [Plan(**d["plan"]).key() for d in emb]
    assert [_tool_calls(trace, f) for f in (0, 2, 4)] == [_tool_calls(embedded_run[1], f) for f in (0, 2, 4)]
    # the requests carry each agent's tools and handoffs as JSON-schema functions
    first = {t["function"]["name"]: t["function"] for t in server.requests[1]["tools"]}
    assert set(first) == {"assess_quality", "transfer_to_orchestrator"}
    assert first["assess_quality"]["parameters"]["required"] == ["frame"]
    aug = {t["function"]["name"]: t for t in server.requests[11]["tools"]}
    assert "low_light" in aug["restore_image"]["function"]["parameters"]["properties"]["degradation"]["enum"]
    assert server.requests[1]["messages"][0]["role"] == "system"
    assert p.records[3].restored == "low_light"


def test_malformed_unknown_and_timeout_fall_back_for_that_decision(server, router, frames, embedded_run):
    script_decision(server, 0, None, answer=_answer(_decisions(embedded_run[1])[0]))
    # frame 2: the Augmenter's call has arguments that are not JSON
    server.add("transfer_to_assessor")
    server.add("assess_quality", {"frame": 2})
    server.add("transfer_to_orchestrator")
    server.add("transfer_to_augmenter")
    server.add("restore_image", '{"frame": 2, "degradation": "low_light"')
    # frame 4: first an unknown tool ... the rest of that decision is embedded; then (frame 4 is the last
    # decision) nothing; a later request would time out
    server.add("transfer_to_mapper")
    trace = TraceWriter()
    team = Team(trace, llm=(server.url, "fake"), timeout_s=10)
    p = _run(router, frames, team, trace)
    fb = [r for r in trace.records if r["event"] == "fallback"]
    assert [(r["frame"], r["agent"]) for r in fb] == [(2, "augmenter"), (4, "orchestrator")]
    assert "arguments are not JSON" in fb[0]["reason"] and "unknown tool 'transfer_to_mapper'" in fb[1]["reason"]
    dec = _decisions(trace)
    assert [d["backend"] for d in dec] == ["llm:fake", "embedded (fallback)", "embedded (fallback)"]
    emb = _decisions(embedded_run[1])
    assert [Plan(**d["plan"]).key() for d in dec] == [Plan(**d["plan"]).key() for d in emb]
    # after the fallback the embedded policy made the Augmenter's call with the right arguments, once
    assert [c for c in _tool_calls(trace, 2) if c[1] == "restore_image"] == [
        ("Augmenter", "restore_image", {"frame": 2, "degradation": "low_light", "method": "auto"})]
    assert len(p.records) == 6 and all(r.expert for r in p.records)


def test_a_final_answer_that_is_not_the_tools_plan_falls_back(server, router, frames, embedded_run):
    emb = _decisions(embedded_run[1])
    wrong = {**_answer(emb[0]), "expert": "no_such_expert"}
    script_decision(server, 0, None, answer=wrong)  # the tools' plan, then a final answer that misstates it
    script_decision(server, 2, "low_light")  # a sentence, not the plan as JSON
    script_decision(server, 4, None, answer=_answer(emb[2]))
    trace = TraceWriter()
    _run(router, frames, Team(trace, llm=(server.url, "fake"), timeout_s=10), trace)
    dec = _decisions(trace)
    assert [d["backend"] for d in dec] == ["embedded (fallback)", "embedded (fallback)", "llm:fake"]
    reasons = [e["reason"] for e in trace.records if e["event"] == "team"] or \
        [r for d in dec for r in d["plan"]["fallbacks"]]
    assert any("expert 'no_such_expert'" in r for r in reasons), reasons
    assert [Plan(**d["plan"]).key() for d in dec] == [Plan(**d["plan"]).key() for d in emb]
    assert dec[2]["answer"] == _answer(emb[2])


def test_answer_problem_by_hand():
    from rtdepth.agents.plan import PlanAnswer, answer_problem

    tools = dict(restore="haze", method="classical", expert="indoor", scale=2.0, quality="haze")
    assert answer_problem(PlanAnswer(**tools), **tools) is None
    assert answer_problem(PlanAnswer(**{**tools, "scale": 2.019}), **tools) is None  # within 1 %
    assert "scale 2.03" in answer_problem(PlanAnswer(**{**tools, "scale": 2.03}), **tools)
    assert "restore None (the tools: 'haze')" in answer_problem(PlanAnswer(**{**tools, "restore": None}), **tools)
    clean = dict(tools, restore=None, method="none", quality="clean")
    assert answer_problem(PlanAnswer(**{**clean, "method": "auto"}), **clean) is None  # no restore: no method
    assert "not a plan" in answer_problem("the plan is fine", **tools)


def test_timeout_falls_back_without_stalling_the_loop(server, router, frames):
    server.add("transfer_to_assessor", delay=3.0)
    trace = TraceWriter()
    team = Team(trace, llm=(server.url, "slow"), timeout_s=0.5)
    p = Perceiver(router, team, trace, SegmentRule(every=0, hold=1))
    t0 = time.perf_counter()
    rec = p.process(frames[0])
    assert time.perf_counter() - t0 < 2.9  # the frame did not wait for the server's 3 s answer
    fb = [r for r in trace.records if r["event"] == "fallback"]
    assert len(fb) == 1 and "timeout" in fb[0]["reason"].lower()
    assert rec.expert is not None and p.plan.backend == "embedded (fallback)"


def test_unreachable_server_falls_back(router, frames):
    import socket

    with socket.socket() as sock:  # a port with nothing listening
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    trace = TraceWriter()
    p = Perceiver(router, Team(trace, llm=(f"http://127.0.0.1:{port}/v1", "m"), timeout_s=5), trace)
    rec = p.process(frames[2])
    fb = [r for r in trace.records if r["event"] == "fallback"]
    assert len(fb) == 1 and "Connection" in fb[0]["reason"]
    assert rec.restored == "low_light" and p.plan.backend == "embedded (fallback)"


def test_embedded_policy_reads_the_request_and_the_observations():
    h = History.read([{"role": "user", "content": json.dumps({"frame": 7, "slam": True})}])
    assert next_action("orchestrator", h)[1] == "transfer_to_assessor"
    assert next_action("assessor", h)[1:] == ("assess_quality", {"frame": 7})
    h.observations["assess_quality"] = {"primary": "haze", "severity": 2}
    assert next_action("orchestrator", h)[1] == "transfer_to_augmenter"
    assert next_action("augmenter", h)[1:] == ("restore_image", {"frame": 7, "degradation": "haze",
                                                                  "method": "auto"})
    h.observations["restore_image"] = {"restored": "haze", "method": "auto"}
    h.observations["estimate_depth"] = {"expert": "outdoor", "scale": 1.1}
    assert next_action("orchestrator", h)[1:] == ("vo_step", {"frame": 7})
    h.observations["vo_step"] = {"ok": True}
    assert next_action("orchestrator", h)[1:] == ("map_update", {"frame": 7})
    h.observations["map_update"] = {"fused": True}
    thought, call, _ = next_action("orchestrator", h)
    assert call is None and json.loads(thought) == {
        "restore": "haze", "method": "auto", "expert": "outdoor", "scale": 1.1, "quality": "haze"}


def test_check_response_rejects_refusals_and_schema_violations():
    from agents import ModelResponse, Usage
    from openai.types.responses import ResponseOutputMessage, ResponseOutputRefusal

    from rtdepth.agents.backends import MalformedCall
    from rtdepth.agents.policy import response
    from rtdepth.agents.toolbox import sdk_tools

    restore_image_tool = sdk_tools()["restore_image"]

    ok = response("restore", "restore_image", {"frame": 1, "degradation": "haze", "method": "auto"})
    check_response(ok, [restore_image_tool], [])
    with pytest.raises(MalformedCall, match="'fog' is not one of"):
        check_response(response("x", "restore_image", {"frame": 1, "degradation": "fog", "method": "auto"}), [restore_image_tool], [])
    with pytest.raises(MalformedCall, match="'frame' is a required property"):
        check_response(response("x", "restore_image", {"degradation": "haze", "method": "auto"}), [restore_image_tool], [])
    refusal = ModelResponse(output=[ResponseOutputMessage(
        id="m", type="message", role="assistant", status="completed",
        content=[ResponseOutputRefusal(type="refusal", refusal="I cannot help with that")])], usage=Usage(),
        response_id=None)
    with pytest.raises(MalformedCall, match="refusal"):
        check_response(refusal, [restore_image_tool], [])


def test_tools_reject_a_wrong_frame_index(router, frames):
    from rtdepth.agents.tools import ToolError, assess_quality

    ctx = FrameContext(router=router)
    ctx.start(frames[0])
    with pytest.raises(ToolError, match="frame 3 is not the current frame"):
        assess_quality(ctx, 3)


def _cli(args):
    from typer.testing import CliRunner

    from rtdepth.cli import app

    return CliRunner().invoke(app, args)


def test_perceive_cli_offline_on_a_rendered_sequence_with_slam(rendered, tmp_path):
    out = tmp_path / "run"
    res = _cli(["perceive", str(rendered), "--out", str(out), "--slam", "--every", "3", "--no-progress"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["frames"] == 6 and s["failed"] == 0 and s["backend"] == "embedded"
    assert [d["frame"] for d in s["decisions"]] == [0, 3]  # start, then every 3 frames
    trace = [json.loads(line) for line in (out / "trace.jsonl").read_text().splitlines()]
    tools = [r["tool"] for r in trace if r["event"] == "tool" and r["frame"] == 0]
    assert tools == ["assess_quality", "estimate_depth", "vo_step", "map_update"]
    assert (out / "slam" / "trajectory.txt").is_file() and (out / "slam" / "metrics.json").is_file()
    assert s["slam"]["frames"] == 6 and s["slam"]["tracked"] >= 4 and s["slam"]["ate_se3_rmse"] is not None
    assert s["depth"]["frames"] == 6
    names = sorted(p.name for p in (out / "depth").iterdir())
    assert len(names) == 12 and names[0].endswith(("_color.png", "_depth.png"))
    assert len((out / "frames.jsonl").read_text().splitlines()) == 6


def test_perceive_cli_offline_on_a_real_sequence(tmp_path):
    if not SEVEN_SCENES.is_dir():
        pytest.skip(f"7-Scenes frames not found at {SEVEN_SCENES}")
    out = tmp_path / "real"
    res = _cli(["perceive", str(SEVEN_SCENES), "--out", str(out), "--max-frames", "4", "--size", "160x120",
                "--save", "png16", "--slam", "--map", "none", "--no-progress"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["frames"] == 4 and s["depth"]["frames"] == 4 and 0 < s["depth"]["abs_rel"] < 2
    assert s["slam"]["frames"] == 4 and (out / "slam" / "trajectory.txt").is_file()
    trace = [json.loads(line) for line in (out / "trace.jsonl").read_text().splitlines()]
    tools = [r["tool"] for r in trace if r["event"] == "tool" and r["frame"] == 0]
    assert tools == ["assess_quality", "estimate_depth", "vo_step"]  # no map: the Orchestrator has no map tool
    assert len(list((out / "depth").glob("*_depth.png"))) == 4


def test_perceive_cli_bad_input_is_one_clear_error(tmp_path):
    res = _cli(["perceive", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "no such folder or video" in res.output
    res = _cli(["perceive", str(tmp_path), "--out", str(tmp_path / "o"), "--llm-model", "m"])
    assert res.exit_code == 2 and "go together" in res.output


def test_an_odometry_failure_is_a_lost_frame_not_a_crash(router, frames, rendered, monkeypatch):
    from rtdepth.slam import SlamConfig, SlamRunner
    from rtdepth.slam.vo import VisualOdometry

    real = VisualOdometry.track

    def track(self, rgb, depth, timestamp=None):
        if len(self.results) == 1:
            raise ValueError("array must not contain infs or NaNs")
        return real(self, rgb, depth, timestamp)

    monkeypatch.setattr(VisualOdometry, "track", track)
    from rtdepth.slam.sequence import open_sequence

    seq = open_sequence(rendered)
    runner = SlamRunner(seq.K, seq.size, None, SlamConfig(eval_every=0), depth_range=seq.depth_range)
    trace = TraceWriter()
    p = Perceiver(router, Team(trace, slam=True), trace, SegmentRule(every=0, hold=1), slam=runner)
    recs = [p.process(f) for f in frames[:3]]
    assert [r.ok for r in recs[:2]] == [True, False] and recs[2].ok is not None
    assert runner.logs[1].reason.startswith("odometry failed: ValueError") and len(runner.trajectory) == 3



def test_map_update_goes_through_the_runners_fusion_guard(router, frames, rendered, monkeypatch):
    """A frame the odometry 'tracks' 10 m away is not fused by the agents' ``map_update`` either (the SLAM
    runner's fusion guard: one code path), and the run's summary says why."""
    from rtdepth.slam import SlamConfig, SlamRunner
    from rtdepth.slam.sequence import open_sequence
    from rtdepth.slam.vo import TrackResult, VisualOdometry

    real = VisualOdometry.track

    def track(self, rgb, depth, timestamp=None):
        res = real(self, rgb, depth, timestamp)
        if len(self.results) != 2:
            return res
        far = res.pose.copy()
        far[:3, 3] += [10.0, 0.0, 0.0]
        self._poses[-1] = far
        return TrackResult(far, True, False, res.n_matches, res.n_inliers)

    monkeypatch.setattr(VisualOdometry, "track", track)
    seq = open_sequence(rendered)
    runner = SlamRunner(seq.K, seq.size, None, SlamConfig(eval_every=0), depth_range=seq.depth_range)
    trace = TraceWriter()
    p = Perceiver(router, Team(trace, slam=True), trace, SegmentRule(every=0, hold=1), slam=runner)
    for f in frames[:2]:
        p.process(f)
    assert runner.logs[0].fused and runner.map.frames == 1
    assert runner.logs[1].ok and not runner.logs[1].fused
    assert runner.logs[1].fusion_note.startswith("fusion skipped: jump of")
    assert runner.map.frames == 1 and runner.summary()["fusion_skipped"][0]["index"] == 1


def _replayed_step(frames, depths, cfg, seq):
    """``SlamRunner.step`` over ``frames`` with a depth source that replays ``depths`` (frame index → array)."""
    from rtdepth.slam import SlamRunner
    from rtdepth.slam.sources import DepthSource

    class Replay(DepthSource):
        name = "replay"

        def __call__(self, rgb, frame):
            return depths[frame.index]

    runner = SlamRunner(seq.K, seq.size, Replay(), cfg, depth_range=seq.depth_range)
    for f in frames:
        runner.step(f)
    return runner


@pytest.mark.parametrize("team", [False, True], ids=["fixed", "agents"])
def test_the_agents_frame_path_and_slam_runner_step_give_the_same_poses_and_logs(router, frames, rendered, team):
    """Round trip: the same frames (one unreadable, held-out views, TSDF fusion) and the same depth through the
    agents' per-frame path (the runner's stages called by the tools) and through ``SlamRunner.step`` give the
    same trajectory, frame logs, held-out views and map. With the agents the low-light frames 2-3 are
    restored for the depth, and the odometry still sees the camera's frames, as ``step`` does (one scale per
    decision here: with ``MapScale`` the plan switch at frame 2 re-anchors the odometry, which ``step`` —
    one depth source — never does; ``test_slam.py`` tests the re-anchoring)."""
    from rtdepth.slam import SlamConfig, SlamRunner
    from rtdepth.slam.sequence import open_sequence

    seq = open_sequence(rendered)
    run_frames = [dataclasses.replace(f, rgb=None, error="cannot decode") if f.index == 4 else f for f in frames]
    cfg = SlamConfig(eval_every=3)
    runner = SlamRunner(seq.K, seq.size, None, cfg, depth_range=seq.depth_range, depth_name="agents (routed)")
    trace = TraceWriter()
    p = Perceiver(router, Team(trace, slam=True) if team else None, trace, SegmentRule(every=0, hold=1),
                  slam=runner, fixed=None if team else "indoor", map_scale=None)
    depths = {}
    for f in run_frames:
        p.process(f)
        if f.rgb is not None:
            depths[f.index] = p.ctx.depth.copy()
    if team:
        assert [r.restored for r in p.records[2:4]] == ["low_light", "low_light"]
    ref = _replayed_step(run_frames, depths, SlamConfig(eval_every=3), seq)

    assert len(runner.trajectory) == len(ref.trajectory) == 6
    assert np.allclose(runner.trajectory.poses, ref.trajectory.poses, atol=1e-9)
    def keep(lg):  # the stage times differ run to run; ``step`` has no restorer here
        return {k: v for k, v in dataclasses.asdict(lg).items() if k not in ("ms", "restored")}

    assert [keep(a) for a in runner.logs] == [keep(b) for b in ref.logs]
    assert [lg.held_out for lg in runner.logs] == [False, True, False, False, False, False]  # 4: unreadable
    assert runner.logs[4].reasons == ["unreadable frame"] and runner.logs[4].bad
    assert [h["index"] for h in runner.held_out] == [h["index"] for h in ref.held_out] == [1]
    assert runner.map.frames == ref.map.frames == sum(lg.fused for lg in ref.logs) > 0
    assert runner.summary()["depth_source"] == "agents (routed)"


def test_a_plan_switch_tracks_with_the_previous_plans_depth_and_reanchors(router, frames, rendered):
    """With the map's scale (the default), the decision at frame 2 (restore low light) changes the depth key:
    the tools hand the odometry the camera's frame and the previous plan's depth of it (the same expert and
    scale on the unrestored frame) as the reference, and the frame becomes the keyframe with the restored
    depth."""
    from rtdepth.agents.tools import run_expert
    from rtdepth.route import RouteDecision
    from rtdepth.slam import SlamConfig, SlamRunner
    from rtdepth.slam.sequence import open_sequence

    seq = open_sequence(rendered)
    runner = SlamRunner(seq.K, seq.size, None, SlamConfig(map="none", eval_every=0), depth_range=seq.depth_range)
    trace = TraceWriter()
    p = Perceiver(router, Team(trace, slam=True, mapping=False), trace, SegmentRule(every=0, hold=1), slam=runner)
    refs, depths = [], []
    dim = [f if f.index not in (2, 3) else dataclasses.replace(  # darker frames (severity 4) have too few
        f, rgb=to_uint8(degrade(g.rgb, "low_light", 2, seed=f.index)))  # features to track on at all
        for f, g in zip(frames[:4], open_sequence(rendered))]
    frames = dim
    for f in frames:
        p.process(f)
        refs.append(p.ctx.reference)
        depths.append(p.ctx.depth)
    assert [r.decision for r in p.records] == ["start", None, "quality clean→low_light", None]
    assert refs[0] is None and refs[1] is None and refs[3] is None and refs[2][0] is frames[2].rgb
    k = router.experts.index(p.records[0].expert)
    before = run_expert(router, frames[2].rgb, RouteDecision(p.records[0].expert, k, p.map_scale.scales[
        p.records[0].expert], []), p.camera)
    assert np.array_equal(refs[2][1], before)  # the unrestored frame at the first plan's scale
    assert not np.array_equal(refs[2][1], depths[2])  # the restored frame's depth, which the odometry keeps
    from rtdepth.slam.geometry import sample_depth
    from rtdepth.slam.vo import clean_depth

    assert runner.logs[2].ok and runner.logs[2].keyframe
    kf = [k for k in runner.vo.keyframes if k.index == 2][-1]  # re-anchored: its points lie on the new depth

    def z(d):
        return sample_depth(clean_depth(d, runner.config.vo.min_depth, runner.config.vo.max_depth), kf.uv)

    has = np.isfinite(kf.points[:, 2])
    assert has.sum() > 20 and np.allclose(kf.points[has, 2], z(depths[2])[has])
    assert not np.allclose(kf.points[has, 2], z(refs[2][1])[has])
