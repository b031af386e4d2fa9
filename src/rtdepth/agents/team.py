"""The four agents of MAV-SLAM (Fig. 1) on the OpenAI Agents SDK, and one decision = one SDK run.

The Orchestrator hands off to the Assessor (``assess_quality``), the Augmenter (``restore_image``) and the
Estimator (``estimate_depth``); each hands back to the Orchestrator, which calls ``vo_step`` and
``map_update`` when SLAM is on and answers with the segment's plan. The agents are the same for every
backend; only their ``model`` differs: :class:`EmbeddedPolicyModel` (offline, deterministic) or the server's
chat-completions model wrapped in :class:`FallbackModel`. The SDK's own trace export is disabled (no network):
the steps go to the JSONL trace through :class:`TraceHooks`.
"""

from __future__ import annotations

import asyncio
import json
import time
from typing import Any

from ..perception import kind_names
from ._sdk import require_sdk
from .backends import DecisionState, FallbackModel, llm_model
from .plan import Plan, PlanAnswer, answer_problem
from .policy import EmbeddedPolicyModel
from .toolbox import ROLES, held_by, sdk_tools
from .tools import FrameContext, restoration_of
from .trace import TraceHooks, TraceWriter


def instructions() -> dict[str, str]:
    """Each agent's instructions (the Augmenter's names the registered degradation kinds)."""
    return {
        "orchestrator": (
            "You are the Orchestrator of a robot's depth-perception pipeline. The user message is JSON with the "
            "frame index, why a decision is due and whether SLAM is on. First hand off to the Assessor to assess "
            "image quality. If the frame is degraded, hand off to the Augmenter to restore it. Then hand off to the "
            "Estimator for depth. If slam is true, call vo_step and then map_update for the frame. Finally answer "
            "with the plan as JSON: restore (the degradation restored, or null), method, expert, scale and "
            "quality, exactly as the tools returned them. Use each tool once per decision; always pass the frame "
            "index given."),
        "assessor": ("You are the Assessor. Call assess_quality for the frame, then hand back to the Orchestrator."),
        "augmenter": (
            "You are the Augmenter. If assess_quality reported a degradation (primary is not 'clean'), call "
            f"restore_image with that degradation (one of {', '.join(kind_names())}) and method 'auto'; then hand "
            "back to the Orchestrator."),
        "estimator": ("You are the Estimator. Call estimate_depth for the frame with expert 'auto' (the learned "
                      "router picks the expert and scale), then hand back to the Orchestrator."),
    }


#: the specialists the Orchestrator hands off to, and what each is for
SPECIALISTS = ROLES[1:]
HANDOFF_DESCRIPTIONS = {
    "assessor": "assesses image quality (degradation class and severity)",
    "augmenter": "restores a degraded frame (denoise, deblur, dehaze, low light ...)",
    "estimator": "estimates metric depth with the routed expert",
}


def build_agents(models: dict[str, Any], slam: bool, mapping: bool = True) -> Any:
    """The Orchestrator ``Agent`` (with handoffs to the three specialists, each handing back) for
    ``models[role]``."""
    require_sdk()
    from agents import Agent

    t, text = sdk_tools(), instructions()

    def tools(role: str) -> list[Any]:
        return [t[x.name] for x in held_by(role, slam, mapping)]

    orch = Agent(name="Orchestrator", instructions=text["orchestrator"], model=models["orchestrator"],
                 tools=tools("orchestrator"), output_type=PlanAnswer)
    orch.handoffs = [Agent(name=role.title(), instructions=text[role], model=models[role], tools=tools(role),
                           handoffs=[orch], handoff_description=HANDOFF_DESCRIPTIONS[role])
                     for role in SPECIALISTS]
    return orch


class Team:
    """One backend's agents; :meth:`decide` runs one decision on the context's current frame → :class:`Plan`.

    ``llm``: ``None`` for the embedded policy, else ``(base_url, model)`` of an OpenAI-compatible server.
    Anything that goes wrong in a server-backed decision (a failed model turn is handled per turn by
    :class:`FallbackModel`; a run error or an incomplete plan here) reruns the decision on the embedded
    policy, traced; the frame loop never sees an exception from the LLM side."""

    def __init__(self, trace: TraceWriter, slam: bool = False, llm: tuple[str, str] | None = None,
                 timeout_s: float = 20.0, max_turns: int = 16, mapping: bool = True) -> None:
        require_sdk()
        from agents import RunConfig, set_tracing_disabled

        set_tracing_disabled(True)  # the SDK's exporter would send traces to api.openai.com
        self.trace, self.slam, self.max_turns = trace, bool(slam), int(max_turns)
        self.mapping = bool(mapping) and self.slam
        self.state = DecisionState()
        self.backend = "embedded" if llm is None else f"llm:{llm[1]}"
        embedded = {r: EmbeddedPolicyModel(r) for r in ROLES}
        self.embedded = build_agents(embedded, self.slam, self.mapping)
        if llm is None:
            self.entry = self.embedded
        else:
            primary = llm_model(llm[0], llm[1], timeout_s=timeout_s)
            self.entry = build_agents({r: FallbackModel(primary, r, self.state, timeout_s) for r in ROLES},
                                      self.slam, self.mapping)
        self.hooks = TraceHooks(trace, self.state)
        self.loop = asyncio.new_event_loop()
        self.run_config = RunConfig(tracing_disabled=True, workflow_name="rtdepth perceive")

    def close(self) -> None:
        self.loop.close()

    def _run(self, agent: Any, ctx: FrameContext, request: dict[str, Any]) -> Any:
        from agents import Runner

        return self.loop.run_until_complete(Runner.run(agent, json.dumps(request), context=ctx, hooks=self.hooks,
                                                       max_turns=self.max_turns, run_config=self.run_config))

    @staticmethod
    def _complete(ctx: FrameContext, slam: bool, answer: Any) -> str | None:
        """Why the decision is not a plan (``None``: it is): a tool not called, or a final answer that is not the
        plan the tools made (:func:`~rtdepth.agents.plan.answer_problem`)."""
        if ctx.report is None:
            return "the frame was never assessed"
        if ctx.decision is None or ctx.depth is None:
            return "no depth was estimated"
        if slam and not ctx.tracked:
            return "vo_step was not called"
        restore = restoration_of(ctx)
        return answer_problem(answer, restore[0] if restore else None, restore[1] if restore else "none",
                              ctx.decision.expert, ctx.decision.scale, ctx.report.primary)

    def decide(self, ctx: FrameContext, reason: str) -> Plan:
        """Run the agents on the current frame; the frame's outputs are left in ``ctx``; the plan returned."""
        t0 = time.perf_counter()
        self.state.reset()
        self.hooks.reset()
        frame = ctx.frame.index
        self.trace.frame = frame
        request = {"frame": frame, "reason": reason, "slam": self.slam, "map": self.mapping}
        final = None
        try:
            final = self._run(self.entry, ctx, request).final_output
            missing = self._complete(ctx, self.slam, final)
        except Exception as err:  # noqa: BLE001 - the loop must go on; the reason is traced
            missing = f"{type(err).__name__}: {str(err)[:200]}"
        backend = self.backend if not self.state.events else "embedded (fallback)"
        if missing is not None:
            self.state.events.append({"role": "team", "reason": f"decision rerun on the embedded policy: {missing}",
                                      "ms": round((time.perf_counter() - t0) * 1e3, 1)})
            self.hooks.flush_fallbacks()
            self.state.fallback = True
            ctx.rgb, ctx.restored, ctx.decision, ctx.depth = ctx.frame.rgb, None, None, None
            final = self._run(self.embedded, ctx, request).final_output
            backend = "embedded (fallback)"
            problem = self._complete(ctx, self.slam, final)
            if problem is not None:  # the embedded policy's own plan: a bug, not a server's misstep
                raise RuntimeError(f"embedded policy, frame {frame}: {problem}")
        # the final answer is the plan of record: checked against the tools' effects above
        plan = Plan(restore=final.restore, method=final.method, expert=final.expert, scale=float(final.scale),
                    quality=final.quality, backend=backend, frame=frame,
                    fallbacks=[e["reason"] for e in self.state.events])
        ms = (time.perf_counter() - t0) * 1e3
        self.trace.write("decision", reason=reason, plan=plan.to_dict(), backend=backend,
                         answer=final.model_dump(), ms=round(ms, 2))
        return plan
