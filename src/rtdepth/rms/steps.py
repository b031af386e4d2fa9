"""The three selections of the RMS algorithm (§5.2, Eqs. 3–5) as pure functions of trial figures.

Step 1, Eq. (3)::

    B* = argmin_B LAT(W_B)   subject to   REL(W_B, D_ori, SigLoss) ≤ γ

Step 2, Eq. (4)::

    W*, D*, L* = argmin_{D, L} REL(W_{B*}, D, L)          (no constraint)

Step 3, Eq. (5)::

    Q* = argmin_Q SIZE(Φ(Q, W*))   subject to   REL(Φ(Q, W*)) ≤ γ,  LAT(Φ(Q, W*)) ≤ τ   [, SIZE ≤ size budget]

Ties are broken deterministically: step 1 by lower REL, then the candidate's position in the config; step 2 by
the position of the recipe, then of the loss (the earlier, usually simpler, one wins); step 3 by lower REL, then
lower latency, then position. An option whose trial failed (or gave a non-finite figure) is never chosen.

When no option is feasible a budget is **never relaxed**: the selection says so in ``message``, is marked
``feasible = False``, and continues with a fallback so that the search can finish and report:

* step 1: the candidate with the lowest REL (ties: lower latency, then position);
* step 3: among the schemes that meet the latency and size budgets, the lowest REL; if none meets them
  either, the lowest REL of all (ties: smaller size, lower latency, position). ``violated`` names the budgets
  the fallback breaks.

Step 2 has no constraint; whether its best REL meets γ is reported (``checks``) but does not decide anything.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Sequence


@dataclass(frozen=True)
class Option:
    """One option of a step with its measured figures (``None`` = not measured / trial failed)."""

    id: str
    label: str
    rel: float | None
    latency_ms: float | None = None
    size_bytes: int | None = None
    order: int = 0
    status: str = "ok"


@dataclass
class Selection:
    """The outcome of one step: the chosen option's id (``None`` when no option has figures), whether it
    satisfies the step's constraints, the rule that decided, a plain-language message, and for every option
    which constraint held (``True``/``False``; ``None`` = no such budget or no figure)."""

    step: int
    chosen: str | None
    feasible: bool
    rule: str
    message: str
    checks: dict[str, dict[str, bool | None]] = field(default_factory=dict)
    violated: list[str] = field(default_factory=list)
    excluded: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _finite(x: float | None) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(float(x))


def _usable(opts: Sequence[Option], need: Iterable[str]) -> tuple[list[Option], list[str]]:
    need = tuple(need)
    good, bad = [], []
    for o in opts:
        if o.status == "ok" and all(_finite(getattr(o, k)) for k in need):
            good.append(o)
        else:
            bad.append(o.id)
    return good, bad


def _check_unique(opts: Sequence[Option]) -> None:
    ids = [o.id for o in opts]
    if len(set(ids)) != len(ids):
        raise ValueError(f"option ids must be unique, got {ids}")


def _held(value: float | None, limit: float | None) -> bool | None:
    if limit is None:
        return None
    if not _finite(value):
        return None
    return float(value) <= float(limit)  # type: ignore[arg-type]


def _fmt_ms(x: float) -> str:
    return f"{x:.2f} ms"


def _fmt_mb(b: float) -> str:
    return f"{b / 1e6:.3f} MB"


def select_base(options: Sequence[Option], gamma: float, tau_ms: float | None = None) -> Selection:
    """Step 1 (Eq. 3): the lowest-latency candidate with REL ≤ γ; fallback: the lowest REL (marked infeasible).

    ``tau_ms`` is not a constraint of Eq. 3; when given, whether each candidate's latency meets it is recorded
    in ``checks`` for the report only."""
    if not gamma > 0:
        raise ValueError(f"gamma must be positive, got {gamma}")
    _check_unique(options)
    good, bad = _usable(options, ("rel", "latency_ms"))
    checks = {o.id: {"rel<=gamma": _held(o.rel, gamma), "latency<=tau (info)": _held(o.latency_ms, tau_ms)}
              for o in options}
    if not good:
        return Selection(1, None, False, "none", f"step 1: none of the {len(options)} candidates produced both a "
                         f"REL and a latency; nothing to choose", checks, ["rel<=gamma"], bad)
    feasible = [o for o in good if o.rel <= gamma]  # type: ignore[operator]
    if feasible:
        best = min(feasible, key=lambda o: (o.latency_ms, o.rel, o.order))
        msg = (f"step 1: B* = {best.label}, the lowest latency ({_fmt_ms(best.latency_ms)}) of the "  # type: ignore[arg-type]
               f"{len(feasible)} of {len(good)} candidates with REL <= gamma = {gamma:g} (its REL {best.rel:.4f})")
        return Selection(1, best.id, True, "eq3", msg, checks, [], bad)
    best = min(good, key=lambda o: (o.rel, o.latency_ms, o.order))
    msg = (f"step 1: INFEASIBLE - no candidate meets REL <= gamma = {gamma:g} (the best REL is {best.rel:.4f}, "
           f"{best.label}); gamma is not relaxed: continuing with the lowest-REL candidate {best.label}, "
           f"marked infeasible")
    return Selection(1, best.id, False, "fallback: lowest REL", msg, checks, ["rel<=gamma"], bad)


def select_recipe(options: Sequence[Option], gamma: float | None = None) -> Selection:
    """Step 2 (Eq. 4): the recipe × loss with the lowest REL (ties: config order). ``gamma`` is informational."""
    _check_unique(options)
    good, bad = _usable(options, ("rel",))
    checks = {o.id: {"rel<=gamma (info)": _held(o.rel, gamma)} for o in options}
    if not good:
        return Selection(2, None, False, "none", f"step 2: none of the {len(options)} recipe x loss trials "
                         f"produced a REL; nothing to choose", checks, [], bad)
    best = min(good, key=lambda o: (o.rel, o.order))
    msg = f"step 2: D*, L* = {best.label}, the lowest REL ({best.rel:.4f}) of {len(good)} trials"
    if gamma is not None and best.rel > gamma:  # type: ignore[operator]
        msg += f" (note: above gamma = {gamma:g}; step 3 cannot meet the REL budget without improving it)"
    return Selection(2, best.id, True, "eq4", msg, checks, [], bad)


def select_compression(options: Sequence[Option], gamma: float, tau_ms: float | None,
                       size_mb: float | None = None) -> Selection:
    """Step 3 (Eq. 5): the smallest artifact with REL ≤ γ, latency ≤ τ (and size ≤ ``size_mb`` MB when given);
    fallback (marked infeasible): the lowest REL among those meeting the latency and size budgets, else the
    lowest REL of all. ``tau_ms=None`` / ``size_mb=None`` mean no such budget."""
    if not gamma > 0:
        raise ValueError(f"gamma must be positive, got {gamma}")
    _check_unique(options)
    good, bad = _usable(options, ("rel", "latency_ms", "size_bytes"))
    size_limit = None if size_mb is None else float(size_mb) * 1e6

    def check(o: Option) -> dict[str, bool | None]:
        return {"rel<=gamma": _held(o.rel, gamma), "latency<=tau": _held(o.latency_ms, tau_ms),
                "size<=budget": _held(o.size_bytes, size_limit)}

    checks = {o.id: check(o) for o in options}
    if not good:
        return Selection(3, None, False, "none", f"step 3: none of the {len(options)} schemes produced REL, "
                         f"latency and size; nothing to choose", checks, [], bad)

    def ok(o: Option, keys: Sequence[str]) -> bool:
        return all(checks[o.id][k] is not False for k in keys)

    everything = ("rel<=gamma", "latency<=tau", "size<=budget")
    feasible = [o for o in good if ok(o, everything)]
    budgets = f"gamma = {gamma:g}, tau = {'none' if tau_ms is None else f'{tau_ms:g} ms'}" + (
        "" if size_mb is None else f", size <= {size_mb:g} MB")
    if feasible:
        best = min(feasible, key=lambda o: (o.size_bytes, o.rel, o.latency_ms, o.order))
        msg = (f"step 3: Q* = {best.label}, the smallest artifact ({_fmt_mb(best.size_bytes)}) of the "  # type: ignore[arg-type]
               f"{len(feasible)} of {len(good)} schemes within {budgets} (REL {best.rel:.4f}, latency "
               f"{_fmt_ms(best.latency_ms)})")  # type: ignore[arg-type]
        return Selection(3, best.id, True, "eq5", msg, checks, [], bad)
    deployable = [o for o in good if ok(o, ("latency<=tau", "size<=budget"))]
    pool, rule = (deployable, "fallback: lowest REL within the latency and size budgets") if deployable else (
        good, "fallback: lowest REL")
    best = min(pool, key=lambda o: (o.rel, o.size_bytes, o.latency_ms, o.order))
    violated = [k for k in everything if checks[best.id][k] is False]
    msg = (f"step 3: INFEASIBLE - no scheme meets all of {budgets}; the budgets are not relaxed: continuing with "
           f"{best.label} ({rule.removeprefix('fallback: ')}), which violates {', '.join(violated)}, "
           f"marked infeasible")
    return Selection(3, best.id, False, rule, msg, checks, violated, bad)


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points ``(latency, rel)`` not dominated by another (lower-or-equal in both and lower in
    one), sorted by latency: the REL–latency trade-off curve of the report."""
    idx = [i for i, (x, y) in enumerate(points) if _finite(x) and _finite(y)]
    front = []
    for i in idx:
        xi, yi = points[i]
        dominated = any((points[j][0] <= xi and points[j][1] <= yi) and (points[j][0] < xi or points[j][1] < yi)
                        for j in idx if j != i)
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: (points[i][0], points[i][1]))
