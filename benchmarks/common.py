"""What every benchmark script shares: the repository's paths, the host description quoted beside every
number, and the one doc writer (:mod:`doc_sections`, re-exported here).

``host()`` is read from the machine, not assumed: the package's ``rtdepth.deploy.bench.host_info`` (the CPU
model, its vector extensions, the library versions; what ``rtdepth bench`` records) with the physical cores
from ``lscpu``, the logical and visible CPUs and torch's intra-op threads; a script stores it in its result
JSON and quotes :func:`host_line` under its tables.

Scripts run as ``python benchmarks/NAME.py`` (the script's folder is then first on ``sys.path``), so
``from common import ...`` needs no ``sys.path`` edit; the package itself comes from the environment
(``pip install -e .``, or ``PYTHONPATH=src``).
"""

from __future__ import annotations

import functools
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

from doc_sections import markers, write_block, write_named, write_section

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
RESULTS = REPO / "benchmarks" / "results"
MODELS = REPO / "src" / "rtdepth" / "assets" / "models"

SLAM_DATA = REPO / "data" / "slam_bench"

__all__ = ["DOCS", "MODELS", "REPO", "RESULTS", "SLAM_DATA", "commands", "host", "host_line", "markers",
           "physical_cores", "publish", "rendered_sequence", "utc_now", "write_block", "write_named", "write_section"]


def physical_cores() -> int | None:
    """Sockets × cores per socket from ``lscpu`` (``None`` without it); ``os.cpu_count()`` counts logical CPUs."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10, check=True,
                             env={**os.environ, "LC_ALL": "C"}).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    f = {k.strip(): v.strip() for k, v in (line.split(":", 1) for line in out.splitlines() if ":" in line)}
    try:
        return int(f["Socket(s)"]) * int(f["Core(s) per socket"])
    except (KeyError, ValueError):
        return None


@functools.lru_cache(maxsize=1)
def _machine() -> dict[str, Any]:
    from rtdepth.deploy.bench import host_info  # the package's own: CPU model, ISA extensions, versions

    info = host_info()
    info["logical_cpus"] = info.pop("cores")
    info["cores"] = physical_cores() or info["logical_cpus"]
    info["cpus_visible"] = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    info["platform"] = platform.platform()
    return info


def host(threads: int | None = None) -> dict[str, Any]:
    """The machine a number was measured on: :func:`rtdepth.deploy.bench.host_info` (CPU model from
    ``/proc/cpuinfo``, ISA extensions, Python / torch / ONNX Runtime / OpenVINO versions) with the physical
    cores (``lscpu``), logical and visible CPUs, the torch threads (``threads``, or torch's current setting)
    and the UTC time."""
    import torch

    return {**_machine(), "threads": int(threads if threads is not None else torch.get_num_threads()),
            "time_utc": utc_now()}


def host_line(threads: int | None = None, note: str = "") -> str:
    """One line for under a table: ``AMD EPYC (2 cores, 2 logical CPUs, avx2), 1 torch thread, torch 2.x``."""
    h = host(threads)
    t = h["threads"]
    isa = ", ".join(h["isa"]) or "no AVX2"
    line = (f"{h['cpu']} ({h['cores']} cores, {h['logical_cpus']} logical CPUs, {isa}), "
            f"{t} torch thread{'s' if t != 1 else ''}, torch {h['torch']}")
    return f"{line}; {note}" if note else line


def utc_now() -> str:
    """``YYYY-MM-DD HH:MM UTC``: the time stamp the results carry."""
    return time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())


def publish(text: str, doc: Path | None, name: str) -> None:
    """Print a script's generated section and, when ``doc`` is given, write it between the markers of ``name``."""
    print(text)
    if doc is not None:
        write_named(doc, name, text)


def rendered_sequence(kind: str, seed: int, frames: int, data: Path = SLAM_DATA) -> Path:
    """The rendered SLAM test sequence ``DATA/KIND_sSEED_FRAMES`` (one sequence, 256×192), rendered once and
    resumed when incomplete — the input of ``slam_tables.py``, ``slam_speed.py`` and ``slam_degraded.py``."""
    from rtdepth.data.synthetic import render_dataset

    out = data / f"{kind}_s{seed}_{frames}"
    if not (out / "dataset.json").is_file() or len(list((out / "meta").glob("*.json"))) < frames:
        render_dataset(out, scene=kind, sequences=1, frames=frames, size=(192, 256), seed=seed, progress=False,
                       resume=True)
    return out


def commands(table: dict[str, Any], argv: list[str], default: str = "run") -> None:
    """Run ``table[argv[0]]()`` (``default`` without arguments); an unknown word exits with the choices."""
    cmd = argv[0] if argv else default
    if cmd not in table:
        raise SystemExit(f"unknown command {cmd!r}: {' | '.join(table)}")
    table[cmd]()
