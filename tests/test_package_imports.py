"""Every module of the package imports without the optional packages (so that ``--doctest-modules`` over
``src/rtdepth``, which imports each module, and ``import rtdepth.x`` on a minimal install both work): optional
dependencies are imported inside the functions that need them, never at module level."""

from __future__ import annotations

import json
import subprocess
import sys

# the extras of pyproject.toml and the packages other layers use when present
OPTIONAL = ["transformers", "huggingface_hub", "onnx", "onnxruntime", "onnxscript", "openvino", "nncf", "open3d",
            "ray", "torch_pruning", "matplotlib", "tensorboard", "h5py", "scipy", "skimage", "fastapi", "uvicorn",
            "httpx", "openai", "agents", "playwright", "evo", "tensorrt", "tflite", "ai_edge_litert"]

_SCRIPT = """
import importlib, json, pkgutil, sys
for name in sys.argv[1:]:
    sys.modules[name] = None  # import name -> ImportError, as if not installed
import rtdepth
modules, failed = [], {}
for info in pkgutil.walk_packages(rtdepth.__path__, "rtdepth."):
    if info.name.endswith("__main__"):
        continue
    modules.append(info.name)
    try:
        importlib.import_module(info.name)
    except Exception as err:
        failed[info.name] = f"{type(err).__name__}: {err}"
print(json.dumps({"modules": modules, "failed": failed}))
"""


#: packages that *are* an optional extra (the web service is the ``serve`` extra): importing them without it
#: may fail, but only with an ImportError; the commands that start them (``rtdepth.cli.serve``) must import.
EXTRA_PACKAGES = ("rtdepth.serve",)


def test_every_module_imports_without_the_optional_packages():
    res = subprocess.run([sys.executable, "-c", _SCRIPT, *OPTIONAL], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert {"rtdepth.models.experts.hub", "rtdepth.config", "rtdepth.cli.models", "rtdepth.cli.serve"} <= set(
        out["modules"])
    extra = {k: v for k, v in out["failed"].items() if k.startswith(EXTRA_PACKAGES)}
    assert all(v.startswith(("ModuleNotFoundError", "ImportError")) for v in extra.values()), extra
    assert {k: v for k, v in out["failed"].items() if k not in extra} == {}
