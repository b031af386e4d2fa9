"""The search report: ``report.md`` and a self-contained ``report.html`` from ``result.json``.

Tables in the form of the paper's: step 1 (REL, latency and size per base model — Table 4 with step 1's REL),
step 2 (REL per recipe × loss per model — Table 3), step 3 (REL / size / latency per compression scheme —
Table 5), each row marked with the constraints it meets and the chosen one in bold. Plots (matplotlib, the
optional extra ``viz``): REL against latency per candidate with the γ and τ lines and the Pareto front, the
recipe × loss grid as a heatmap, and size / REL / latency per scheme. The PNGs are written to ``OUT/plots/``
(linked from the Markdown) and embedded in the HTML as base64 ``data:`` URIs, so the HTML needs no other
file. Without matplotlib both reports say so where the plots would be.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..utils import write_bytes_atomic
from .steps import pareto_front

__all__ = ["write_report", "render_markdown", "render_html", "make_plots", "MATPLOTLIB_NOTE"]

MATPLOTLIB_NOTE = "plots omitted: matplotlib is not installed (pip install 'rtdepth[viz]')"


# --- formatting --------------------------------------------------------------------------------------------
def _num(x: Any, fmt: str = ".4f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return format(x, fmt)


def _mb(b: Any) -> str:
    return "–" if b is None else f"{b / 1e6:.3f}"


def _mark(v: Any) -> str:
    return {True: "yes", False: "NO", None: "–"}[v]


class Table:
    """Headers and rows of strings, with the rows to emphasise (the chosen option)."""

    def __init__(self, headers: Sequence[str], rows: Sequence[Sequence[str]], bold: Sequence[int] = ()) -> None:
        self.headers, self.rows, self.bold = list(headers), [list(r) for r in rows], set(bold)

    def markdown(self) -> str:
        def esc(s: str) -> str:
            return s.replace("|", "\\|")

        lines = ["| " + " | ".join(esc(h) for h in self.headers) + " |",
                 "|" + "|".join("---" for _ in self.headers) + "|"]
        for i, r in enumerate(self.rows):
            cells = [f"**{esc(c)}**" if i in self.bold and c not in ("", "–") else esc(c) for c in r]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def html(self) -> str:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in self.headers)
        body = []
        for i, r in enumerate(self.rows):
            cls = ' class="chosen"' if i in self.bold else ""
            body.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>")
        return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _step1_table(result: Mapping[str, Any]) -> Table:
    s1 = result["steps"]["1"]
    chosen = s1["selection"]["chosen"]
    rows, bold = [], []
    for i, r in enumerate(s1["trials"]):
        c = r.get("checks") or {}
        lat = r.get("latency") or {}
        rows.append([r["label"], "train" if r["train"] else "as is", _num(r["rel"]), _num(r["latency_ms"], ".2f"),
                     _num(lat.get("p90"), ".2f"), _mb(r["size_bytes"]),
                     "–" if r.get("params") is None else f"{r['params'] / 1e6:.2f} M",
                     _mark(c.get("rel<=gamma")), _mark(c.get("latency<=tau (info)")),
                     r["status"] if r["status"] == "ok" else f"failed: {r.get('error')}"])
        if r["hash"] == chosen:
            bold.append(i)
    return Table(["model", "weights", "REL", "latency p50 (ms)", "p90 (ms)", "size (MB)", "params", "REL ≤ γ",
                  "LAT ≤ τ (info)", "status"], rows, bold)


def _step2_table(result: Mapping[str, Any]) -> Table | None:
    s2 = result["steps"]["2"]
    if s2["skipped"] or not s2["trials"]:
        return None
    models = list(dict.fromkeys(r["model"] for r in s2["trials"]))
    losses = list(dict.fromkeys(r["loss"] for r in s2["trials"]))
    recipes = list(dict.fromkeys(r["recipe"] for r in s2["trials"]))
    chosen = s2["selection"]["chosen"]
    cell = {(r["model"], r["recipe"], r["loss"]): r for r in s2["trials"]}
    headers = ["augmentation"] + [f"{m} {l}" if len(models) > 1 else l for m in models for l in losses]
    rows = []
    for recipe in recipes:
        row = [recipe]
        for m in models:
            for l in losses:
                r = cell.get((m, recipe, l))
                txt = "–" if r is None else (_num(r["rel"]) if r["status"] == "ok" else "failed")
                if r is not None and r["hash"] == chosen:
                    txt = f"{txt} *"
                row.append(txt)
        rows.append(row)
    return Table(headers, rows)


def _step3_table(result: Mapping[str, Any]) -> Table:
    s3 = result["steps"]["3"]
    chosen = s3["selection"]["chosen"]
    target = (result.get("target") or {}).get("backend")
    rows, bold = [], []
    for i, r in enumerate(s3["trials"]):
        c = r.get("checks") or {}
        backend = r.get("backend") or "–"
        if target and r.get("backend") and r["backend"] != target:  # one backend per comparison, or say so
            backend += f" (target {target} cannot run it)"
        rows.append([r["scheme"], _num(r["rel"]), _mb(r["size_bytes"]), _num(r["latency_ms"], ".2f"),
                     backend, r.get("format") or "–", _mark(c.get("rel<=gamma")),
                     _mark(c.get("latency<=tau")), _mark(c.get("size<=budget")),
                     r["status"] if r["status"] == "ok" else f"failed: {r.get('error')}"])
        if r["hash"] == chosen:
            bold.append(i)
    return Table(["scheme", "REL", "size (MB)", "latency p50 (ms)", "backend", "format", "REL ≤ γ", "LAT ≤ τ",
                  "size ≤ budget", "status"], rows, bold)


def _summary_table(result: Mapping[str, Any]) -> Table:
    ch, b = result["choice"], result["budgets"]
    tgt = result["target"]
    rows = [
        ["B* (base model)", str(ch["B*"])],
        ["D* (augmentation)", str(ch["D*"]) if ch["D*"] is not None else "– (step 2 skipped)"],
        ["L* (loss)", str(ch["L*"]) if ch["L*"] is not None else "–"],
        ["Q* (compression)", str(ch["Q*"])],
        ["REL / latency / size of the result",
         f"{_num(ch['rel'])} / {_num(ch['latency_ms'], '.2f')} ms / {_mb(ch['size_bytes'])} MB"],
        ["feasible", "yes" if ch["feasible"] else "NO (" + ", ".join(ch["infeasible_steps"]) + ")"],
        ["budgets", f"γ = {b['gamma']:g}, τ = " + ("none" if b["tau_ms"] is None else f"{b['tau_ms']:g} ms")
         + ", size " + ("none" if b["size_mb"] is None else f"≤ {b['size_mb']:g} MB")],
        ["target", f"{tgt['backend']}, {tgt['threads']} thread(s), median of {tgt['runs']} runs"],
        ["REL measured on", f"split {result['data'].get('val_split')!r}, protocol {result['eval']['protocol']}"],
        ["artifact", f"{ch['artifact']}/" if ch["artifact"] else "none"],
    ]
    m = result.get("machine") or {}
    if m:
        rows.append(["machine", f"{m.get('cpu')} ({m.get('cpu_count')} CPUs), torch {m.get('torch')}, "
                                f"onnxruntime {m.get('onnxruntime')}"])
    return Table(["", ""], rows)


# --- plots -------------------------------------------------------------------------------------------------
def make_plots(result: Mapping[str, Any]) -> dict[str, bytes] | None:
    """PNG bytes of the three figures by file name, or ``None`` when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    out: dict[str, bytes] = {}
    b = result["budgets"]

    def png(fig: Any) -> bytes:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        return buf.getvalue()

    # REL vs latency, candidates (and the compressed W*), γ/τ lines, Pareto front
    s1 = [r for r in result["steps"]["1"]["trials"] if r["status"] == "ok"]
    if s1:
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        pts = [(r["latency_ms"], r["rel"]) for r in s1]
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=46, color="tab:blue", label="base models (step 1)",
                   zorder=3)
        for r in s1:
            ax.annotate(r["label"], (r["latency_ms"], r["rel"]), textcoords="offset points", xytext=(5, 4), fontsize=8)
        front = pareto_front(pts)
        if len(front) > 1:
            ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "--", color="tab:blue", alpha=0.6,
                    label="Pareto front")
        s3 = [r for r in result["steps"]["3"]["trials"] if r["status"] == "ok"]
        if s3:
            ax.scatter([r["latency_ms"] for r in s3], [r["rel"] for r in s3], marker="s", s=30, color="tab:orange",
                       label="W* compressed (step 3)", zorder=3)
            for r in s3:
                ax.annotate(r["scheme"], (r["latency_ms"], r["rel"]), textcoords="offset points", xytext=(5, -10),
                            fontsize=7, color="tab:orange")
        ax.axhline(b["gamma"], color="tab:red", lw=1, label=f"γ = {b['gamma']:g}")
        if b["tau_ms"] is not None:
            ax.axvline(b["tau_ms"], color="tab:green", lw=1, label=f"τ = {b['tau_ms']:g} ms")
        ax.set_xlabel(f"latency p50 (ms, {result['target']['backend']}, {result['target']['threads']} thr)")
        ax.set_ylabel("REL (abs_rel)")
        ax.set_title("Step 1: REL vs latency")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        out["rel_latency.png"] = png(fig)

    # recipe × loss heatmap per model
    s2 = result["steps"]["2"]
    if not s2["skipped"] and s2["trials"]:
        models = list(dict.fromkeys(r["model"] for r in s2["trials"]))
        recipes = list(dict.fromkeys(r["recipe"] for r in s2["trials"]))
        losses = list(dict.fromkeys(r["loss"] for r in s2["trials"]))
        cell = {(r["model"], r["recipe"], r["loss"]): r for r in s2["trials"]}
        fig, axes = plt.subplots(1, len(models), figsize=(2.2 + 1.6 * len(losses) * len(models),
                                                          1.2 + 0.45 * len(recipes)), squeeze=False)
        for ax, m in zip(axes[0], models):
            grid = [[(cell[(m, rc, l)]["rel"] if (m, rc, l) in cell and cell[(m, rc, l)]["rel"] is not None
                      else float("nan")) for l in losses] for rc in recipes]
            im = ax.imshow(grid, cmap="viridis_r", aspect="auto")
            ax.set_xticks(range(len(losses)), losses)
            ax.set_yticks(range(len(recipes)), recipes if ax is axes[0][0] else [""] * len(recipes), fontsize=8)
            for i, row in enumerate(grid):
                for j, v in enumerate(row):
                    txt = "failed" if math.isnan(v) else f"{v:.4f}"
                    chosen = cell.get((m, recipes[i], losses[j]), {}).get("hash") == s2["selection"]["chosen"]
                    ax.text(j, i, txt + (" *" if chosen else ""), ha="center", va="center", fontsize=8,
                            color="white", fontweight="bold" if chosen else "normal")
            ax.set_title(m, fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.05, label="REL")
        fig.suptitle("Step 2: REL per recipe × loss", fontsize=10, y=1.04)
        out["recipe_loss.png"] = png(fig)

    # size / REL / latency per scheme
    s3 = [r for r in result["steps"]["3"]["trials"] if r["status"] == "ok"]
    if s3:
        names = [r["scheme"] for r in s3]
        chosen = result["steps"]["3"]["selection"]["chosen"]
        colors = ["tab:orange" if r["hash"] == chosen else "tab:gray" for r in s3]
        fig, axes = plt.subplots(1, 3, figsize=(max(7.5, 1.1 * len(names) * 3), 3.2))
        for ax, key, title, limit in ((axes[0], "size_bytes", "size (MB)",
                                       None if b["size_mb"] is None else b["size_mb"]),
                                      (axes[1], "rel", "REL", b["gamma"]),
                                      (axes[2], "latency_ms", "latency p50 (ms)", b["tau_ms"])):
            vals = [r[key] / 1e6 if key == "size_bytes" else r[key] for r in s3]
            ax.bar(range(len(names)), vals, color=colors)
            ax.set_xticks(range(len(names)), names, rotation=35, ha="right", fontsize=8)
            ax.set_title(title, fontsize=9)
            if limit is not None:
                ax.axhline(limit, color="tab:red", lw=1)
            ax.grid(axis="y", alpha=0.3)
        fig.suptitle("Step 3: compression schemes (chosen in orange, budgets in red)", fontsize=10)
        out["compression.png"] = png(fig)
    return out


# --- documents ---------------------------------------------------------------------------------------------
_CAPTIONS = {
    "rel_latency.png": "REL vs latency per candidate, with the γ and τ lines and the Pareto front",
    "recipe_loss.png": "REL per recipe × loss (the chosen cell marked *)",
    "compression.png": "size / REL / latency per compression scheme",
}


def _failures(result: Mapping[str, Any]) -> list[str]:
    out = []
    for step in ("1", "2", "3"):
        for r in result["steps"][step]["trials"]:
            if r.get("status") != "ok" and r.get("error"):
                name = r.get("label") or f"{r.get('recipe', '')} {r.get('loss', '')}".strip() or r.get("scheme")
                out.append(f"step {step} {name} [{r['hash']}]: {r['error']}")
    return out


def _sections(result: Mapping[str, Any]) -> list[tuple[str, str, Any]]:
    """(title, lead text, Table | plot name | None) in order."""
    s = result["steps"]
    secs: list[tuple[str, str, Any]] = [("Result", "", _summary_table(result))]
    secs.append(("Step 1 — base model (Eq. 3, cf. Table 4)", s["1"]["selection"]["message"], _step1_table(result)))
    secs.append(("", "", "rel_latency.png"))
    t2 = _step2_table(result)
    lead2 = s["2"]["selection"]["message"]
    if t2 is not None:
        lead2 += " — REL per augmentation recipe (rows) and loss (columns); * marks D*, L*."
    secs.append(("Step 2 — augmentation recipe × loss (Eq. 4, cf. Table 3)", lead2, t2))
    if t2 is not None:
        secs.append(("", "", "recipe_loss.png"))
    backends = sorted({str(r["backend"]) for r in s["3"].get("trials", []) if r.get("backend")})
    where = (f"every latency measured on {backends[0]}, the target runtime" if len(backends) == 1 else
             "the runtime each latency was measured on (a PyTorch target runs INT8 and structured pruning on ONNX "
             "Runtime: compare those rows across backends with care)")
    lead3 = (s["3"]["selection"]["message"] + " — size: bytes on disk of the artifact; for magnitude-pruned schemes "
             f"the sparse weight file (bit mask + non-zeros), as the paper's Table 5 counts pruning; backend: {where}.")
    secs.append(("Step 3 — compression (Eq. 5, cf. Table 5)", lead3, _step3_table(result)))
    secs.append(("", "", "compression.png"))
    return secs


def render_markdown(result: Mapping[str, Any], plots: Mapping[str, bytes] | None) -> str:
    """``report.md``: the tables, the selection messages and links to ``plots/*.png``."""
    lines = [f"# RMS search: {result['name']}", ""]
    if plots is None:
        lines += [f"> {MATPLOTLIB_NOTE}", ""]
    for title, lead, body in _sections(result):
        if title:
            lines += [f"## {title}", ""]
        if lead:
            lines += [lead, ""]
        if isinstance(body, Table):
            lines += [body.markdown(), ""]
        elif isinstance(body, str) and plots is not None and body in plots:
            lines += [f"![{_CAPTIONS[body]}](plots/{body})", ""]
    fails = _failures(result)
    if fails:
        lines += ["## Failed trials", ""] + [f"- {f}" for f in fails] + [""]
    t = result["trials"]
    lines += [f"This invocation: {t['run']} trial(s) run, {t['cached']} taken from the cache, {t['failed']} failed; "
              f"wall time {result['wall_s']:.1f} s.", ""]
    return "\n".join(lines)


_CSS = """body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:2em auto;max-width:70em;color:#222}
table{border-collapse:collapse;margin:.6em 0 1.4em}th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left}
th{background:#f0f0f0}tr.chosen td{font-weight:bold;background:#fff4e0}img{max-width:100%;margin:.5em 0}
.note{background:#fff8d0;padding:.5em 1em;border-left:4px solid #e0b000}figcaption{color:#666;font-size:.9em}"""


def render_html(result: Mapping[str, Any], plots: Mapping[str, bytes] | None) -> str:
    """``report.html``: the same content, self-contained (inline CSS, plots as base64 PNG ``data:`` URIs)."""
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>RMS search: {html.escape(str(result['name']))}</title><style>{_CSS}</style></head><body>",
             f"<h1>RMS search: {html.escape(str(result['name']))}</h1>"]
    if plots is None:
        parts.append(f'<p class="note">{html.escape(MATPLOTLIB_NOTE)}</p>')
    for title, lead, body in _sections(result):
        if title:
            parts.append(f"<h2>{html.escape(title)}</h2>")
        if lead:
            parts.append(f"<p>{html.escape(lead)}</p>")
        if isinstance(body, Table):
            parts.append(body.html())
        elif isinstance(body, str) and plots is not None and body in plots:
            data = base64.b64encode(plots[body]).decode("ascii")
            parts.append(f'<figure><img alt="{html.escape(_CAPTIONS[body])}" src="data:image/png;base64,{data}">'
                         f"<figcaption>{html.escape(_CAPTIONS[body])}</figcaption></figure>")
    fails = _failures(result)
    if fails:
        parts.append("<h2>Failed trials</h2><ul>" + "".join(f"<li>{html.escape(f)}</li>" for f in fails) + "</ul>")
    t = result["trials"]
    parts.append(f"<p>This invocation: {t['run']} trial(s) run, {t['cached']} taken from the cache, {t['failed']} "
                 f"failed; wall time {result['wall_s']:.1f} s.</p></body></html>")
    return "\n".join(parts)


def write_report(result: Mapping[str, Any], out: str | os.PathLike) -> dict[str, Path]:
    """Write ``OUT/report.md``, ``OUT/report.html`` and ``OUT/plots/*.png``; returns the paths written."""
    out = Path(out)
    plots = make_plots(result)
    written: dict[str, Path] = {}
    if plots:
        for name, data in plots.items():
            p = out / "plots" / name
            write_bytes_atomic(p, data)
            written[name] = p
    write_bytes_atomic(out / "report.md", render_markdown(result, plots).encode())
    write_bytes_atomic(out / "report.html", render_html(result, plots).encode())
    written["report.md"] = out / "report.md"
    written["report.html"] = out / "report.html"
    return written
