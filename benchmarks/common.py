"""What every benchmark script shares: the repository's paths, the host description quoted beside every
number, and the one doc writer (:mod:`doc_sections`, re-exported here).

``host()`` is read from the machine, not assumed: the CPU model from ``lscpu`` (``/proc/cpuinfo`` without it),
physical cores and logical CPUs, the visible CPUs, torch's intra-op threads, and the library versions; a
script stores it in its result JSON and quotes :func:`host_line` under its tables.

Scripts run as ``python benchmarks/NAME.py`` (the script's folder is then first on ``sys.path``), so
``from common import ...`` needs no ``sys.path`` edit; the package itself comes from the environment
(``pip install -e .``, or ``PYTHONPATH=src``).
"""

from __future__ import annotations

import functools
import os
import platform
import re
import subprocess
import time
from pathlib import Path
from typing import Any

from doc_sections import markers, write_block, write_named, write_section

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
RESULTS = REPO / "benchmarks" / "results"
MODELS = REPO / "src" / "rtdepth" / "assets" / "models"

__all__ = ["DOCS", "MODELS", "REPO", "RESULTS", "cpu_info", "host", "host_line", "markers", "utc_now",
           "write_block", "write_named", "write_section"]


def _lscpu() -> dict[str, str]:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10, check=True,
                             env={**os.environ, "LC_ALL": "C"}).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    return {k.strip(): v.strip() for k, v in (line.split(":", 1) for line in out.splitlines() if ":" in line)}


def _proc_cpuinfo() -> dict[str, str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {}
    out: dict[str, str] = {}
    for line in text.splitlines():
        if ":" in line:
            k, v = (s.strip() for s in line.split(":", 1))
            out.setdefault(k, v)
    out["processors"] = str(len(re.findall(r"^processor\s*:", text, flags=re.M)))
    return out


@functools.lru_cache(maxsize=1)
def cpu_info() -> dict[str, Any]:
    """``{"model", "cores", "logical", "flags"}``: the CPU model name, physical cores (sockets × cores per
    socket), logical CPUs and whether AVX2 / AVX-512 are there — from ``lscpu``, else ``/proc/cpuinfo``, else
    ``platform``."""
    ls = _lscpu()
    if ls.get("Model name"):
        sockets = int(ls.get("Socket(s)", "1") or 1)
        per = int(ls.get("Core(s) per socket", "0") or 0)
        logical = int(ls.get("CPU(s)", str(os.cpu_count() or 0)))
        model, flags = ls["Model name"], ls.get("Flags", "")
        cores = sockets * per or logical
    else:
        ci = _proc_cpuinfo()
        model = ci.get("model name") or platform.processor() or platform.machine()
        flags = ci.get("flags", "")
        logical = int(ci.get("processors") or os.cpu_count() or 0)
        cores = int(ci.get("cpu cores") or logical)
    names = set(flags.split())
    return {"model": model, "cores": cores, "logical": logical,
            "isa": "avx512" if "avx512f" in names else "avx2" if "avx2" in names else platform.machine()}


def host(threads: int | None = None) -> dict[str, Any]:
    """The machine a number was measured on: CPU (:func:`cpu_info`), the CPUs this process may use, the torch
    threads (``threads``, or torch's current setting), versions of Python, torch, numpy, and the UTC time."""
    info: dict[str, Any] = {"cpu": cpu_info()["model"], "cores": cpu_info()["cores"],
                            "logical_cpus": cpu_info()["logical"], "isa": cpu_info()["isa"],
                            "cpus_visible": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                            else os.cpu_count(),
                            "platform": platform.platform(), "python": platform.python_version()}
    try:
        import torch

        info["torch"] = torch.__version__
        info["threads"] = int(threads if threads is not None else torch.get_num_threads())
    except ImportError:  # pragma: no cover - every benchmark environment has torch
        info["threads"] = threads
    try:
        import numpy

        info["numpy"] = numpy.__version__
    except ImportError:  # pragma: no cover
        pass
    info["time_utc"] = utc_now()
    return info


def host_line(threads: int | None = None, note: str = "") -> str:
    """One line for under a table: ``AMD EPYC (2 cores, 2 logical CPUs, AVX2), 1 torch thread, torch 2.x``."""
    h = host(threads)
    t = h.get("threads")
    line = (f"{h['cpu']} ({h['cores']} cores, {h['logical_cpus']} logical CPUs, {str(h['isa']).upper()}), "
            f"{t} torch thread{'s' if t != 1 else ''}, torch {h.get('torch', '?')}")
    return f"{line}; {note}" if note else line


def utc_now() -> str:
    """``YYYY-MM-DD HH:MM UTC``: the time stamp the results carry."""
    return time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
