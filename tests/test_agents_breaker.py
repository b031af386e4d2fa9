"""The LLM circuit breaker (issue 25 §5): after a timeout the server is not asked again for the next
``retry_after`` decisions (each answered by the embedded policy at once, the trace saying why), then it is."""

from __future__ import annotations

import time

import pytest

from rtdepth.agents import Perceiver, SegmentRule, Team, TraceWriter
from test_agents import frames, rendered, router, server  # noqa: F401  (fixtures)


def test_a_hanging_server_is_skipped_for_the_next_decisions(server, router, frames, monkeypatch):  # noqa: F811
    monkeypatch.setenv("RTDEPTH_LLM_RETRY_AFTER", "2")
    for _ in range(8):
        server.add("transfer_to_assessor", delay=3.0)  # every answer comes too late
    trace = TraceWriter()
    team = Team(trace, llm=(server.url, "slow"), timeout_s=1.0)
    p = Perceiver(router, team, trace, SegmentRule(every=1))  # a decision on every frame
    times, asked = [], []
    for f in frames[:4]:
        t0 = time.perf_counter()
        p.process(f)
        times.append(time.perf_counter() - t0)
        asked.append(len(server.requests))
    # frame 0 waits for the timeout; frames 1 and 2 do not ask; frame 3 asks again (and times out again)
    assert asked[0] == asked[1] == asked[2] and asked[3] == asked[0] + 1
    assert times[1] < 1.0 and times[2] < 1.0, times  # under the timeout: the server was not waited for
    fb = [r for r in trace.records if r["event"] == "fallback"]
    reasons = [r["reason"] for r in fb]
    assert "timeout" in reasons[0].lower()
    assert reasons[1].startswith("skipped") and "retrying after 1 decision" in reasons[1]
    assert reasons[2].startswith("skipped") and "retrying after 0 decision" in reasons[2]
    assert "timeout" in reasons[3].lower()
    team.close()


def test_retry_after_must_be_a_count(monkeypatch):
    from rtdepth.agents.backends import DecisionState

    monkeypatch.setenv("RTDEPTH_LLM_RETRY_AFTER", "-1")
    with pytest.raises(ValueError, match="RTDEPTH_LLM_RETRY_AFTER"):
        DecisionState()
