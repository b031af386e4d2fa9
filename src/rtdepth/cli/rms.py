"""``rtdepth rms CONFIG|--preset NAME --out DIR [key=value …]``: the three-step RMS configuration search."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from .app import app
from .console import EXIT_SOME_FAILED, err, fail, out as stdout


def _split_args(args: list[str]) -> tuple[Optional[str], list[str]]:
    """The first argument without ``=`` (or an existing file) is the config; ``key=value`` ones are overrides."""
    config, overrides = None, []
    for a in args:
        if config is None and ("=" not in a or Path(a).is_file()):
            config = a
        elif "=" in a:
            overrides.append(a)
        else:
            raise typer.BadParameter(f"{a!r}: only one CONFIG may be given (then key=value overrides)")
    return config, overrides


@app.command("rms")
def rms_command(
    args: Optional[List[str]] = typer.Argument(None, help="search config YAML (optional with --preset), then "
                                                          "dotted overrides, e.g. budgets.gamma=0.1"),
    preset: Optional[str] = typer.Option(None, "--preset", help="application preset: car, outdoor_robot, "
                                                                "indoor_robot, edge_cpu, quick, micro, …"),
    out: Optional[Path] = typer.Option(None, "--out", help="search folder (trials cache, report, final/)"),
    executor: Optional[str] = typer.Option(None, "--executor", help="local | process | ray (default: the config's)"),
    address: Optional[str] = typer.Option(None, "--address", help="Ray cluster address (with --executor ray)"),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="parallel trials (process / ray)"),
    threads: Optional[int] = typer.Option(None, "--threads", min=1, help="torch threads per training trial"),
    list_presets: bool = typer.Option(False, "--list-presets", help="list the presets and exit"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="show progress"),
) -> None:
    """Choose base model (Eq. 3), recipe and loss (Eq. 4) and compression (Eq. 5) under REL/latency/size budgets.

    Finished trials are cached in OUT/trials/: rerunning (e.g. after an interruption) resumes without redoing
    them. Writes OUT/result.json, OUT/report.md, OUT/report.html and the chosen artifact OUT/final/.
    """
    from ..rms import config as rcfg

    if list_presets:
        for name in rcfg.list_presets():
            data = rcfg.preset_dict(name)
            b = data.get("budgets", {})
            stdout.print(f"{name:16s} gamma={b.get('gamma')} tau_ms={b.get('tau_ms')} size_mb={b.get('size_mb')} "
                         f"backend={data.get('target', {}).get('backend', 'torch')}", highlight=False)
        return
    if out is None:
        fail("--out DIR is required")
    from .paths import check_output_folder

    check_output_folder(out)
    config, overrides = _split_args(list(args or []))
    for flag, key, value in (("--executor", "executor.kind", executor), ("--address", "executor.address", address),
                             ("--workers", "executor.workers", workers), ("--threads", "executor.threads", threads)):
        if value is not None:
            overrides.append(f"{key}={value}")
    try:
        cfg = rcfg.load_search_config(config, preset=preset, overrides=overrides)
    except rcfg.ConfigError as e:
        fail(e)

    from ..rms.search import SearchError, run_search

    try:
        result = run_search(cfg, out, progress=progress, console=err)
    except (SearchError, ImportError, FileNotFoundError, ValueError) as e:
        fail(e, EXIT_SOME_FAILED)
    ch = result["choice"]
    state = "[green]feasible[/]" if ch["feasible"] else f"[yellow]INFEASIBLE ({', '.join(ch['infeasible_steps'])})[/]"
    lat = "–" if ch["latency_ms"] is None else f"{ch['latency_ms']:.2f} ms"
    rel = "–" if ch["rel"] is None else f"{ch['rel']:.4f}"
    size = "–" if ch["size_bytes"] is None else f"{ch['size_bytes'] / 1e6:.2f} MB"
    stdout.print(f"B* = {ch['B*']}, D* = {ch['D*']}, L* = {ch['L*']}, Q* = {ch['Q*']}: REL {rel}, latency {lat}, "
                 f"size {size} - {state}", highlight=False)
    t = result["trials"]
    stdout.print(f"{t['run']} trial(s) run, {t['cached']} cached, {t['failed']} failed in {result['wall_s']:.1f} s; "
                 f"report: {Path(out) / 'report.html'}, artifact: "
                 f"{Path(out) / ch['artifact'] if ch['artifact'] else 'none'}", highlight=False)
