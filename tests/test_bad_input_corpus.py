"""The bad-input corpus (issue 25): hostile command lines over every command, run as subprocesses through the
real entry point. Each case asserts the exit code (0 ok, 1 some inputs failed, 2 bad usage or input), one
``error:`` line naming the bad thing, no traceback, no library chatter on stderr, and no file written outside
the case's output folder; the full-disk cases also check that the work finished before the disk filled up is
kept and listed.

Unwritable outputs use a path under a regular file (``FILE/sub``), which fails for root too; a read-only and a
1 MiB tmpfs are mounted when the tests run as root (skipped otherwise). Cases run grouped by command, one
process per group (:mod:`bad_input_driver`), so that the interpreter start-up is paid once per group.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
MODEL = "speed_synth_indoor"  # shipped: no training, loads in a fraction of a second
ROUTER = "router_indoor_outdoor"
NOISE = ("Premature end of JPEG file", "Corrupt JPEG data", "moov atom not found", "Traceback")


@dataclass
class Case:
    """One command line: ``argv`` (``{W}`` is the workspace, ``{RO}`` a read-only and ``{FULL}`` a 1 MiB
    filesystem), the exit ``code``, ``needle``s the error line (code 2) or stderr (code 1) must hold, and
    ``out``: the only place the case may write (relative to the workspace; ``None``: nowhere)."""

    id: str
    group: str
    argv: list[str]
    code: int
    needle: tuple[str, ...]
    out: str | None = None
    env: dict[str, str] = field(default_factory=dict)
    needs: str | None = None  # "ro" / "full": a tmpfs mount


def C(id: str, group: str, argv: str, code: int, *needle: str, out: str | None = None, needs: str | None = None,
      env: dict[str, str] | None = None) -> Case:
    return Case(id, group, argv.split(), code, needle, out, env or {}, needs)


CASES = [
    # -- degrade / restore / assess: outputs, inputs, the pixel limit, the 8x8 minimum ----------------------
    C("degrade-out-file", "quality", "degrade good.png --kind noise --out FILE", 2, "--out FILE", "existing file"),
    C("degrade-out-under-file", "quality", "degrade good.png --kind noise --out FILE/sub", 2, "FILE/sub",
      "which is a file"),
    C("degrade-out-readonly", "quality", "degrade good.png --kind noise --out {RO}/o", 2, "read-only", needs="ro"),
    C("degrade-all-missing", "quality", "degrade missing.png --kind noise --out o", 2, "no images to degrade"),
    C("degrade-only-video", "quality", "degrade bad.mp4 --kind noise --out o", 2, "no images to degrade"),
    C("degrade-bad-kind", "quality", "degrade good.png --kind fog --out o", 2, "--kind"),
    C("degrade-bomb", "quality", "degrade bomb.png --kind noise --out o --no-progress", 1,
      "20000x20000", "16777216 pixels", out="o"),
    C("degrade-1x1", "quality", "degrade tiny.png --kind noise --out o --no-progress", 1, "8x8", out="o"),
    C("degrade-disk-full", "quality", "degrade big --kind noise --out {FULL}/d --no-progress", 2,
      "no space left on device", "stopped after", needs="full"),
    C("restore-out-under-file", "quality", "restore good.png --assessor classical --out FILE/x", 2, "FILE/x"),
    C("restore-out-readonly", "quality", "restore good.png --assessor classical --out {RO}/x", 2, "read-only",
      needs="ro"),
    C("restore-all-missing", "quality", "restore missing.png --assessor classical --out o", 2,
      "no images to restore"),
    C("restore-bad-method", "quality", "restore good.png --method magic --out o", 2, "--method"),
    C("assess-json-folder", "quality", "assess good.png --assessor classical --json sub", 2, "--json sub",
      "is a folder"),
    C("assess-json-under-file", "quality", "assess good.png --assessor classical --json FILE/a.json", 2,
      "FILE/a.json"),
    C("assess-json-readonly", "quality", "assess good.png --assessor classical --json {RO}/a.json", 2,
      "read-only", needs="ro"),
    C("assess-truncated-jpeg", "quality", "assess trunc.jpg --assessor classical --no-progress", 1,
      "truncated JPEG"),
    C("assess-bomb", "quality", "assess bomb.png --assessor classical --no-progress", 1, "16777216 pixels"),
    C("assess-limit-configured", "quality", "assess good.png --assessor classical --no-progress", 1,
      "the limit is 1000 pixels", env={"RTDEPTH_MAX_PIXELS": "1000"}),
    C("assess-1x1", "quality", "assess tiny.png --assessor classical --no-progress", 1, "8x8"),
    C("assess-bad-assessor", "quality", "assess good.png --assessor oracle", 2, "oracle"),
    # -- predict ----------------------------------------------------------------------------------------------
    C("predict-fx-nan", "predict", f"predict {MODEL} good.png --out o --fx nan", 2, "--fx", "finite"),
    C("predict-fx-inf", "predict", f"predict {MODEL} good.png --out o --fx inf", 2, "--fx", "finite"),
    C("predict-fov-nan", "predict", f"predict {MODEL} good.png --out o --fov nan", 2, "--fov"),
    C("predict-out-file", "predict", f"predict {MODEL} good.png --out FILE", 2, "--out FILE"),
    C("predict-out-under-file", "predict", f"predict {MODEL} good.png --out FILE/o", 2, "FILE/o"),
    C("predict-out-readonly", "predict", f"predict {MODEL} good.png --out {{RO}}/o", 2, "read-only", needs="ro"),
    C("predict-bad-video", "predict", f"predict {MODEL} bad.mp4 --out o --no-progress", 1, "bad.mp4",
      "cannot open video", out="o"),
    C("predict-truncated-jpeg", "predict", f"predict {MODEL} trunc.jpg --out o --no-progress", 1,
      "truncated JPEG", out="o"),
    C("predict-bomb", "predict", f"predict {MODEL} bomb.png --out o --no-progress", 1, "16777216 pixels", out="o"),
    C("predict-bad-save", "predict", f"predict {MODEL} good.png --out o --save exr", 2, "--save"),
    C("predict-disk-full", "predict", f"predict {MODEL} big --out {{FULL}}/p --save npy,color --no-progress", 2,
      "no space left on device", "stopped after", needs="full"),
    # -- eval -------------------------------------------------------------------------------------------------
    C("eval-json-under-file", "eval", f"eval {MODEL} --data folder:nodata --json FILE/m.json", 2, "FILE/m.json"),
    C("eval-json-folder", "eval", f"eval {MODEL} --data folder:nodata --json sub", 2, "--json sub", "is a folder"),
    C("eval-json-readonly", "eval", f"eval {MODEL} --data folder:nodata --json {{RO}}/m.json", 2, "read-only",
      needs="ro"),
    C("eval-csv-under-file", "eval", f"eval {MODEL} --data folder:nodata --csv FILE/m.csv", 2, "FILE/m.csv"),
    C("eval-min-depth-nan", "eval", f"eval {MODEL} --data folder:nodata --min-depth nan", 2, "--min-depth"),
    C("eval-max-depth-inf", "eval", f"eval {MODEL} --data folder:nodata --max-depth inf", 2, "--max-depth"),
    C("eval-missing-data", "eval", f"eval {MODEL} --data folder:nodata --no-progress", 2, "nodata"),
    # -- export -----------------------------------------------------------------------------------------------
    C("export-not-onnx", "export", f"export {MODEL} --out out", 2, "--out out", ".onnx"),
    C("export-opset-3", "export", f"export {MODEL} --out m.onnx --opset 3", 2, "--opset", "11 to 20"),
    C("export-size-not-multiple", "export", f"export {MODEL} --out m.onnx --size 100x77 --no-verify", 2,
      "--size 100x77", "divisible by 32"),
    C("export-size-garbage", "export", f"export {MODEL} --out m.onnx --size big", 2, "--size"),
    C("export-out-under-file", "export", f"export {MODEL} --out FILE/m.onnx", 2, "FILE/m.onnx"),
    C("export-out-readonly", "export", f"export {MODEL} --out {{RO}}/m.onnx", 2, "read-only", needs="ro"),
    C("export-tol-nan", "export", f"export {MODEL} --out m.onnx --tol nan", 2, "--tol"),
    # -- compress ---------------------------------------------------------------------------------------------
    C("compress-out-existing", "compress", f"compress {MODEL} --scheme fp16 --out sub", 2, "--out sub",
      "already exists", "--overwrite"),
    C("compress-out-under-file", "compress", f"compress {MODEL} --scheme fp16 --out FILE/c", 2, "FILE/c"),
    C("compress-out-readonly", "compress", f"compress {MODEL} --scheme fp16 --out {{RO}}/c", 2, "read-only",
      needs="ro"),
    C("compress-json-under-file", "compress", f"compress {MODEL} --scheme fp16 --out c --json FILE/c.json", 2,
      "FILE/c.json"),
    C("compress-calib-empty", "compress", f"compress {MODEL} --scheme int8 --out c --calib folder:empty", 2,
      "--calib folder:empty"),
    C("compress-bad-scheme", "compress", f"compress {MODEL} --scheme int3 --out c", 2, "int3"),
    C("compress-lr-nan", "compress", f"compress {MODEL} --scheme fp16 --out c --finetune-lr nan", 2,
      "--finetune-lr"),
    # -- train ------------------------------------------------------------------------------------------------
    C("train-empty-config", "train", "train empty.yaml", 2, "empty.yaml", "empty"),
    C("train-config-folder", "train", "train sub", 2, "sub", "is a folder"),
    C("train-unknown-model", "train", "train speed_synth_indoor_basic model.name=nope out=t --no-progress", 2,
      "model.name", "unknown model 'nope'"),
    C("train-out-file", "train", "train speed_synth_indoor_basic out=FILE --no-progress", 2, "out=FILE",
      "existing file"),
    C("train-out-under-file", "train", "train speed_synth_indoor_basic out=FILE/t --no-progress", 2, "out=FILE/t"),
    C("train-lr-nan", "train", "train speed_synth_indoor_basic optim.lr=nan", 2, "optim.lr", "finite"),
    C("train-bad-override", "train", "train speed_synth_indoor_basic optim.lr=fast", 2, "optim.lr"),
    # -- route ------------------------------------------------------------------------------------------------
    C("route-train-lr-inf", "route", "route train route_indoor_outdoor_fast grpo.lr=inf", 2, "grpo.lr", "finite"),
    C("route-train-out-file", "route", "route train route_indoor_outdoor_fast out=FILE --no-progress", 2,
      "out=FILE"),
    C("route-train-truncated-checkpoint", "route",
      "route train route_indoor_outdoor_fast out=rrun --resume --no-progress", 2, "checkpoint.pt",
      "cannot read route checkpoint"),
    C("route-eval-json-under-file", "route", f"route eval {ROUTER} --data folder:nodata --json FILE/r.json", 2,
      "FILE/r.json"),
    C("route-eval-json-folder", "route", f"route eval {ROUTER} --data folder:nodata --json sub", 2, "is a folder"),
    C("route-eval-json-readonly", "route", f"route eval {ROUTER} --data folder:nodata --json {{RO}}/r.json", 2,
      "read-only", needs="ro"),
    C("route-eval-truncated-policy", "route", "route eval badrouter --data folder:nodata --no-progress", 2,
      "policy.safetensors", "truncated"),
    # -- slam, bench, perceive --------------------------------------------------------------------------------
    C("slam-out-under-file", "other", "slam sub --out FILE/s", 2, "FILE/s"),
    C("slam-out-readonly", "other", "slam sub --out {RO}/s", 2, "read-only", needs="ro"),
    C("slam-voxel-nan", "other", "slam sub --out s --voxel nan", 2, "--voxel"),
    C("slam-depth-trunc-inf", "other", "slam sub --out s --depth-trunc inf", 2, "--depth-trunc"),
    C("bench-size-not-multiple", "other", f"bench {MODEL} --size 64x48", 2, "--size 64x48", "divisible by 32"),
    C("bench-json-folder", "other", f"bench {MODEL} --json sub", 2, "--json sub"),
    C("synth-out-under-file", "other", "synth FILE/s", 2, "OUT FILE/s", "which is a file"),
    C("models-json-folder", "other", "models speed --json sub", 2, "--json sub", "is a folder"),
    C("demo-out-under-file", "other", "demo --out FILE/d", 2, "--out FILE/d"),
    C("rms-out-under-file", "other", "rms --preset micro --out FILE/r", 2, "--out FILE/r"),
    C("perceive-out-under-file", "other", "perceive tinyd --out FILE/p", 2, "FILE/p"),
    C("perceive-timeout-nan", "other", "perceive tinyd --out p --llm-timeout nan", 2, "--llm-timeout"),
    C("perceive-1x1", "other", "perceive tinyd --out p --no-progress", 1, "1x1", "8x8", out="p"),
]


# -- the workspace --------------------------------------------------------------------------------------------
def _png_header_only(path: Path, width: int, height: int) -> None:
    """A PNG whose header says ``width``×``height`` (the pixel data is one empty chunk): a decompression bomb
    as far as any reader that trusts the header is concerned, in 57 bytes."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"")) +
                     chunk(b"IEND", b""))


def _workspace(w: Path) -> None:
    import cv2

    rng = np.random.default_rng(0)
    cv2.imwrite(str(w / "good.png"), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    ok, jpg = cv2.imencode(".jpg", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    (w / "trunc.jpg").write_bytes(jpg.tobytes()[: len(jpg) // 2])
    _png_header_only(w / "bomb.png", 20000, 20000)
    cv2.imwrite(str(w / "tiny.png"), np.zeros((1, 1, 3), np.uint8))
    (w / "bad.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"\x00" * 64)
    (w / "FILE").write_text("a regular file")
    (w / "empty.yaml").write_text("")
    (w / "sub").mkdir()
    (w / "sub" / "keep.txt").write_text("x")
    (w / "empty").mkdir()
    (w / "tinyd").mkdir()
    cv2.imwrite(str(w / "tinyd" / "t.png"), np.zeros((1, 1, 3), np.uint8))
    (w / "big").mkdir()  # incompressible frames: a few fill the 1 MiB filesystem
    for i in range(12):
        cv2.imwrite(str(w / "big" / f"f{i:02d}.png"), rng.integers(0, 255, (192, 256, 3), dtype=np.uint8))
    (w / "rrun").mkdir()
    (w / "rrun" / "checkpoint.pt").write_bytes(b"PK\x03\x04" + b"\x00" * 100)  # a zip cut short
    router = REPO / "src" / "rtdepth" / "assets" / "models" / ROUTER
    (w / "badrouter").mkdir()
    (w / "badrouter" / "router.json").write_text((router / "router.json").read_text())
    (w / "badrouter" / "policy.safetensors").write_bytes((router / "policy.safetensors").read_bytes()[:1000])


def _mount(path: Path, options: str) -> bool:
    path.mkdir()
    if os.geteuid() != 0:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                          capture_output=True).returncode == 0


def _files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """Run every case (grouped by command, one process per group); returns ``(results, workspaces, mounts)``."""
    base = tmp_path_factory.mktemp("corpus")
    mounts = {"ro": base / "ro"}
    mounted = {"ro": _mount(mounts["ro"], "ro,size=64k")}
    for case in CASES:  # each full-disk case gets a filesystem of its own
        if case.needs == "full":
            mounts[case.id] = base / f"{case.id}.fs"
            mounted[case.id] = mounted["full"] = _mount(mounts[case.id], "size=1m")
    home = base / "home"
    home.mkdir()
    results, spaces = {}, {}
    groups: dict[str, list[dict]] = {}
    for case in CASES:
        if case.needs and not mounted[case.id if case.needs == "full" else case.needs]:
            continue
        w = base / case.id
        w.mkdir()
        _workspace(w)
        spaces[case.id] = (w, _files(w))
        full = str(mounts.get(case.id, ""))
        argv = [a.replace("{RO}", str(mounts["ro"])).replace("{FULL}", full) for a in case.argv]
        groups.setdefault(case.group, []).append({"id": case.id, "argv": argv, "cwd": str(w), "env": case.env})
    env = {**os.environ, "PYTHONPATH": f"{REPO / 'src'}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
           "HOME": str(home), "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1", "COLUMNS": "200"}
    env.pop("RTDEPTH_MAX_PIXELS", None)
    env.pop("RTDEPTH_MAX_SIDE", None)
    try:
        for name, cases in groups.items():
            cases_file, results_file = base / f"{name}.cases.json", base / f"{name}.results.json"
            cases_file.write_text(json.dumps(cases))
            proc = subprocess.run([sys.executable, str(Path(__file__).with_name("bad_input_driver.py")),
                                   str(cases_file), str(results_file)], env=env, capture_output=True, text=True,
                                  timeout=600)
            assert proc.returncode == 0, proc.stderr[-3000:]
            results.update(json.loads(results_file.read_text()))
        yield results, spaces, mounts, mounted, home
    finally:
        for key, path in mounts.items():
            if mounted.get(key):
                subprocess.run(["umount", str(path)], capture_output=True)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, corpus) -> None:
    results, spaces, mounts, mounted, home = corpus
    if case.needs and not mounted.get(case.needs):
        pytest.skip(f"needs a {case.needs} tmpfs (mounting one needs root)")
    r = results[case.id]
    err = r["stderr"]
    for noise in NOISE:
        assert noise not in err and noise not in r["stdout"], f"{noise!r} on the output:\n{err}"
    assert r["code"] == case.code, f"exit {r['code']}, expected {case.code}:\n{err}"
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    if case.code == 2 and not errors and "Invalid value for" in err:  # the option parser's own usage error
        errors = [" ".join(line.strip("│ ") for line in err.splitlines() if "Invalid value for" in line)]
    if case.code == 2:
        assert len(errors) == 1, f"expected one error line:\n{err}"
        for needle in case.needle:
            assert needle.lower() in errors[0].lower(), f"{needle!r} not in {errors[0]!r}"
    else:
        for needle in case.needle:
            assert needle.lower() in err.lower(), f"{needle!r} not on stderr:\n{err}"
    w, before = spaces[case.id]
    new = {p for p in _files(w) - before if case.out is None or not p.startswith(case.out.rstrip("/") + "/")}
    assert not new, f"files written outside the output folder: {sorted(new)}"
    assert not (home / "intel").exists(), "OpenVINO telemetry wrote under ~/intel"


def test_disk_full_keeps_the_finished_work(corpus) -> None:
    """predict and degrade into a 1 MiB filesystem: one message, and the manifest lists exactly the files
    written before the disk filled up (none unlisted, none missing)."""
    results, spaces, mounts, mounted, *_ = corpus
    if not mounted.get("full"):
        pytest.skip("needs a 1 MiB tmpfs (mounting one needs root)")
    p = mounts["predict-disk-full"] / "p"
    manifest = json.loads((p / "predictions.json").read_text())
    listed = {f for e in manifest["frames"] for f in e["files"].values()}
    assert manifest["frames"], "some frames fit before the disk filled up"
    on_disk = {q.name for q in p.iterdir() if q.is_file()} - {"predictions.json", "predictions.journal.jsonl"}
    assert on_disk == listed
    assert results["predict-disk-full"]["stderr"].count("no space left on device") == 1
    d = mounts["degrade-disk-full"] / "d"
    report = json.loads((d / "degradations.json").read_text())
    listed = {Path(e["output"]).name for e in report["images"]}
    assert listed and listed == {q.name for q in d.iterdir() if q.suffix == ".png"}


def test_json_is_standard_and_the_last_write_keeps_the_result(tmp_path, capsys) -> None:
    """No bare NaN in any JSON file (null, or refused with strict=True); a result whose write fails at the end
    is kept in a temporary file the one error line names."""
    import typer

    from rtdepth.cli.paths import write_json_output
    from rtdepth.utils import write_json_atomic

    write_json_atomic(tmp_path / "a.json", {"rmse": float("nan"), "x": [1.0, float("inf")]})
    assert json.loads((tmp_path / "a.json").read_text()) == {"rmse": None, "x": [1.0, None]}
    with pytest.raises(ValueError, match=r"nan at rmse"):
        write_json_atomic(tmp_path / "b.json", {"rmse": float("nan")}, strict=True)
    (tmp_path / "FILE").write_text("x")
    with pytest.raises(typer.Exit) as exit_:
        write_json_output(tmp_path / "FILE" / "r.json", {"abs_rel": 0.125})
    assert exit_.value.exit_code == 2
    line = capsys.readouterr().err.strip()
    kept = Path(line.rsplit("kept in ", 1)[1])
    assert json.loads(kept.read_text()) == {"abs_rel": 0.125}
    kept.unlink()


def test_openvino_telemetry_is_opted_out() -> None:
    code = ("import os; os.environ.pop('OPENVINO_TELEMETRY_OPTOUT', None); "
            "import rtdepth.deploy.backends.openvino; print(os.environ['OPENVINO_TELEMETRY_OPTOUT'])")
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.stdout.strip() == "1", out.stderr
