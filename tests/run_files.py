"""Run the suite as one pytest process per test file, ``--jobs`` at a time, longest first; what ``make test`` runs.

Why one process per file: a single process running the whole suite was killed by SIGSEGV about four minutes
in, in different tests each time (torch.compile's and the DDP test's child processes), with no fault trace;
no file crashes on its own. Separate processes also let two files run side by side on a 2-core machine (each
on one torch thread), which halves the wall time.

    python tests/run_files.py                  # every tests/test_*.py, then the docstring examples
    python tests/run_files.py --jobs 1 -- -x   # one at a time; arguments after -- go to every pytest
    python tests/run_files.py --record         # also rewrite tests/durations.json from this run

Each file's output is printed whole when it finishes (never interleaved), with its wall time; the exit status
is 1 when any file failed (they are listed at the end), 0 otherwise. Files are started longest first by the
seconds in ``tests/durations.json`` (unknown files first of all), so the two streams end close together.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DURATIONS = ROOT / "tests" / "durations.json"


def targets() -> list[str]:
    """Every test file, then the package (its doctests), as paths relative to the repository root."""
    return [str(p.relative_to(ROOT)) for p in sorted((ROOT / "tests").glob("test_*.py"))] + ["src/rtdepth"]


def longest_first(files: list[str], durations: dict[str, float]) -> list[str]:
    """Unknown files first (they may be long), then by recorded seconds, longest first."""
    return sorted(files, key=lambda f: -durations.get(f, float("inf")))


def run_one(target: str, pytest_args: list[str]) -> tuple[str, int, float, str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as log:  # a file, not a pipe: a chatty test cannot block on a full pipe
        rc = subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *pytest_args, target],
                             cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
        log.seek(0)
        return target, rc, time.perf_counter() - t0, log.read()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="files run at once (default: "
                   "min(2, CPUs))")
    p.add_argument("--record", action="store_true", help="write this run's wall times to tests/durations.json")
    p.add_argument("files", nargs="*", help="test files (default: all, then the package's doctests)")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f"--jobs must be >= 1, got {args.jobs}")
    durations = json.loads(DURATIONS.read_text()) if DURATIONS.is_file() else {}
    files = longest_first(args.files or targets(), durations)
    failed: list[str] = []
    took: dict[str, float] = {}
    t0 = time.perf_counter()
    with ThreadPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(run_one, f, extra) for f in files]
        for fut in as_completed(futures):
            target, rc, wall, out = fut.result()
            took[target] = round(wall, 1)
            ok = rc == 0 or (rc == 5 and bool(extra))  # 5: no test selected, as `-k` may leave a file
            if not ok:
                failed.append(target)
            print(f"{'PASS' if ok else 'FAIL'} {target} ({wall:.0f} s)\n{out.rstrip()}\n", flush=True)
    total = time.perf_counter() - t0
    if args.record:
        DURATIONS.write_text(json.dumps(dict(sorted(took.items())), indent=1) + "\n")
    print(f"{len(files)} test files in {total / 60:.1f} min with {args.jobs} at a time; "
          + (f"{len(failed)} failed: {' '.join(sorted(failed))}" if failed else "all passed"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
