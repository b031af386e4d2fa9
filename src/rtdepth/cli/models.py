"""``rtdepth models [PATTERN]``: every registered model with its parameters, MACs at the native input size,
native size (WxH), output stride, depth range and output kind.

Models are built with random weights on PyTorch's ``meta`` device (shapes only, no memory, no weights needed),
so the whole zoo is listed in seconds; statistics do not depend on weight values. Foundation experts are built
from their published architecture (``weights=None``), never downloaded. A model that cannot run on ``meta``
(ZoeDepth-NK's data-dependent head routing) is built on the CPU instead — at once for real-time models, and
for experts only with ``--slow-macs`` (about a minute for a 345 M-parameter model); otherwise its MACs are
left out and the table says why.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer
from rich.table import Table

from .app import app
from .console import EXIT_SOME_FAILED, err, fail, info, out


def _build(name: str, device: str | None) -> Any:
    from ..models import create_model, model_tags

    kwargs: dict[str, Any] = {"weights": None} if "expert" in model_tags(name) else {}
    if device is None:
        return create_model(name, **kwargs)
    import torch

    with torch.device(device):
        return create_model(name, **kwargs)


def describe_model(name: str, macs: bool = True, slow_macs: bool = False) -> dict[str, Any]:
    """Statistics of registered model ``name`` (see the module docstring for how it is built)."""
    from ..models import count_macs, count_parameters, model_tags

    tags = sorted(model_tags(name))
    expert = "expert" in tags
    info: dict[str, Any] = {"name": name, "tags": tags, "params": None, "macs": None, "input_size": None,
                            "input_hw": None, "output_stride": None, "min_depth": None, "max_depth": None,
                            "output_kind": None, "hub_id": None, "note": ""}
    notes: list[str] = []
    if expert:
        from ..models.experts import VARIANTS

        info["hub_id"] = VARIANTS[name].hub_id
        notes.append("published architecture, random weights (weights: hub id)")
    try:
        model = _build(name, "meta")
        on_meta = True
    except ImportError as err:  # transformers missing for an expert
        info["note"] = f"not built: {err}"
        return info
    except Exception:  # a model whose construction needs real tensors
        model, on_meta = _build(name, None), False
    info.update(params=count_parameters(model), input_size=f"{model.input_size[1]}x{model.input_size[0]}",
                input_hw=list(model.input_size), output_stride=model.output_stride, min_depth=model.min_depth,
                max_depth=model.max_depth, output_kind=model.output_kind)
    if macs:
        try:
            info["macs"] = count_macs(model, model.input_size)
        except Exception as err:
            if not on_meta:
                raise
            if expert and not slow_macs:
                notes.append(f"MACs not counted: cannot run on the meta device ({type(err).__name__}); "
                             f"--slow-macs counts them on the CPU")
            else:
                model = _build(name, None)
                info["macs"] = count_macs(model, model.input_size)
                notes.append("MACs counted on the CPU")
    info["note"] = "; ".join(notes)
    return info


def _fmt_range(info: dict[str, Any]) -> str:
    if info["output_kind"] is None:
        return "?"
    if info["output_kind"] != "metric":
        return "relative"
    return f"{info['min_depth']:g}–{info['max_depth']:g} m"


def _fmt_count(n: int | None, unit: float, digits: int) -> str:
    return "–" if n is None else f"{n / unit:.{digits}f}"


@app.command("models")
def models_command(
    pattern: str = typer.Argument("*", help="shell pattern on model names, e.g. 'speed*'"),
    tag: Optional[str] = typer.Option(None, "--tag", help="only models with this tag: realtime | expert"),
    json_path: Optional[Path] = typer.Option(None, "--json", help="also write the table as JSON to this file"),
    macs: bool = typer.Option(True, "--macs/--no-macs", help="count MACs at the native input size"),
    slow_macs: bool = typer.Option(False, "--slow-macs", help="count MACs on the CPU for experts that cannot "
                                   "run on the meta device (ZoeDepth-NK: about a minute)"),
) -> None:
    """List the registered models: parameters, MACs at native size, native size, output stride, depth range."""
    from ..models import list_models
    from .paths import check_output_file, write_json_output

    check_output_file(json_path, "--json", "models.json")
    names = list_models(pattern, tag=tag)
    if not names:
        fail(f"no registered model matches {pattern!r}" + (f" with tag {tag!r}" if tag else "")
             + f"; models: {', '.join(list_models())}", EXIT_SOME_FAILED)
    rows = []
    with err.status("building models on the meta device…"):
        for name in names:
            rows.append(describe_model(name, macs=macs, slow_macs=slow_macs))
    table = Table(title=f"rtdepth models ({len(rows)})")
    for col, justify in (("name", "left"), ("tags", "left"), ("params (M)", "right"), ("GMACs", "right"),
                         ("input WxH", "right"), ("stride", "right"), ("depth range", "left"), ("output", "left"),
                         ("note", "left")):
        table.add_column(col, justify=justify, overflow="fold")
    for r in rows:
        table.add_row(r["name"], ",".join(r["tags"]), _fmt_count(r["params"], 1e6, 3), _fmt_count(r["macs"], 1e9, 3),
                      r["input_size"] or "–", str(r["output_stride"] or "–"), _fmt_range(r),
                      r["output_kind"] or "–", r["note"])
    out.print(table)
    if json_path is not None:
        write_json_output(json_path, {"models": rows, "macs_note": "MACs of one forward pass at the native "
                                      "input size, batch 1 (torch.utils.flop_counter, MACs = FLOPs / 2)"})
        info(f"wrote {json_path}")
