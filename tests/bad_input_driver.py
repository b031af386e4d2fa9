"""Run many ``rtdepth`` command lines in one process, each through the real entry point (``rtdepth.cli.main``)
with file descriptors 1 and 2 captured, so library output written below Python (libjpeg, FFmpeg) is seen too.

``python bad_input_driver.py CASES.json RESULTS.json``: CASES is a list of ``{"id", "argv", "cwd", "env"}``;
RESULTS maps each id to ``{"code", "stdout", "stderr"}`` (``code`` is ``"exception"`` when something escaped
``main``, with the traceback in ``stderr``). Used by ``test_bad_input_corpus.py`` (one process per command
group: the start-up is paid once per group, not once per case).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import traceback


def _run(case: dict) -> dict:
    from rtdepth.cli import main

    saved_env = dict(os.environ)
    os.environ.update(case.get("env") or {})
    cwd = os.getcwd()
    os.chdir(case["cwd"])
    files = [tempfile.TemporaryFile(mode="w+b") for _ in range(2)]
    saved_fds = [os.dup(1), os.dup(2)]
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(files[0].fileno(), 1)
    os.dup2(files[1].fileno(), 2)
    sys.argv = ["rtdepth", *case["argv"]]
    try:
        main()
        code: object = 0
    except SystemExit as err:
        code = 0 if err.code is None else err.code
    except BaseException:  # noqa: BLE001 - what a user would see as a traceback
        traceback.print_exc()
        code = "exception"
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved_fds[0], 1)
        os.dup2(saved_fds[1], 2)
        for fd in saved_fds:
            os.close(fd)
        os.chdir(cwd)
        os.environ.clear()
        os.environ.update(saved_env)
    out = []
    for f in files:
        f.seek(0)
        out.append(f.read().decode("utf-8", "replace"))
        f.close()
    return {"code": code, "stdout": out[0], "stderr": out[1]}


def run_cases(cases_path: str, results_path: str) -> None:
    with open(cases_path) as f:
        cases = json.load(f)
    results = {c["id"]: _run(c) for c in cases}
    with open(results_path, "w") as f:
        json.dump(results, f)


if __name__ == "__main__":
    run_cases(sys.argv[1], sys.argv[2])
