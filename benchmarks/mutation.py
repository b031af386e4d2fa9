"""Mutation testing of the core numeric modules with mutmut: which planted bugs the module's own tests miss.

    pip install -e ".[mutation]"
    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/mutation.py                 # every module in MODULES
    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/mutation.py slam/errors.py  # only these (keys of MODULES)
    python benchmarks/mutation.py --tables                                     # docs/TESTING.md from the JSON

For each module: a scratch copy of the project (``src/``, ``tests/``, ``pyproject.toml`` plus a
``[tool.mutmut]`` section naming the module and its test files) in ``--work`` (default
``/tmp/rtdepth-mutation/<module>``), ``mutmut run --max-children N`` in it (mutmut rewrites each function of
the module into a trampoline over its mutants and runs, for each mutant, only the tests that call that
function), and the verdicts read back from mutmut's ``mutants/<file>.meta``. A mutant is *killed* when a test
fails, *survived* when they all pass, *timeout* when they run past mutmut's limit (counted as caught: the
planted bug made a test hang), *no tests* when no selected test calls the function.

Results: ``benchmarks/results/mutation.json`` (per module: counts, the survivors with their diffs) and the
generated section of ``docs/TESTING.md`` (the table and the command). Equivalent mutants (a change that cannot
alter any result) are listed by name with the reason in ``EQUIVALENT`` below and in the doc; the score is
``caught / (total - equivalent)``. Not run by CI (minutes per module).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "mutation.json"
DOC = REPO / "docs" / "TESTING.md"
BEGIN, END = "<!-- mutation:begin -->", "<!-- mutation:end -->"  # the one marker style (doc_sections)
GOAL = 0.90

# module (under src/rtdepth, a file or a package folder ending in "/") -> the test files that own it
MODULES: dict[str, list[str]] = {
    "slam/errors.py": ["tests/test_slam_errors.py", "tests/test_slam_geometry.py"],
    "route/cache.py": ["tests/test_route_cache.py", "tests/test_route_grpo.py", "tests/test_route_router.py"],
    "slam/geometry.py": ["tests/test_slam_geometry.py", "tests/test_slam_degeneracy.py",
                         "tests/test_slam_robust.py"],
    "route/grpo.py": ["tests/test_route_grpo.py"],
    "losses.py": ["tests/test_losses.py"],
    "perception/degradations.py": ["tests/test_perception_degrade.py", "tests/test_perception_assess.py"],
    "metrics/": ["tests/test_metrics.py", "tests/test_temporal.py", "tests/test_edge_acc.py",
                 "tests/test_engine_eval.py"],
    "models/canonical.py": ["tests/test_canonical.py", "tests/test_predict_contract.py"],
    "models/predict.py": ["tests/test_predict_checks.py", "tests/test_predict_contract.py", "tests/test_canonical.py",
                          "tests/test_tta.py"],
    "engine/inference.py": ["tests/test_load_any.py", "tests/test_engine_predict.py", "tests/test_canonical.py",
                            "tests/test_predict_contract.py",
                            "tests/test_engine_eval.py", "tests/test_tta.py"],
}

# mutant name -> why no test can tell it from the original (filled in from the survivors, one by one)
_EVO_DEFAULT = "evo's RPE defaults are delta_unit=Unit.frames and all_pairs=False (and None is as falsy as False)"
EQUIVALENT: dict[str, str] = {
    # engine/inference.py
    **{f"rtdepth.engine.inference.x__read_plugins__mutmut_{k}": "entry-point names are lower case already (the "
       "suffixes and the marker files rtdepth declares), so lower() or not changes no key" for k in (14, 15, 18)},
    **{f"rtdepth.engine.inference.x_load_any__mutmut_{k}": "'none registered' is unreachable: the package's own "
       "entry points always declare formats" for k in (42, 43)},
    **{f"rtdepth.engine.inference.x_load_any__mutmut_{k}": "model.to(None) / skipping .to(None) keep the device: "
       "every tensor is on the CPU here" for k in (49, 51)},
    **{f"rtdepth.engine.inference.x_model_identity__mutmut_{k}": "the files-digest includes each file's absolute "
       "path, size and mtime, so it is only ever compared on the same machine within a version: renaming a key of "
       "its head, or json.dumps' ordering and default, changes no equality" for k in
       (107, 108, 109, 110, 111, 116, 119, 120, 125, 128, 129, 134, 135, 137, 138, 139)},
    # models/predict.py
    "rtdepth.models.predict.x_uses_focal__mutmut_13": "bool(None) is bool(False)",
    "rtdepth.models.predict.x_resize_depth__mutmut_33": "the depth is checked to be 4-D: shape[+2:] is shape[-2:]",
    "rtdepth.models.predict.x_resize_depth__mutmut_34": "shape[-3:] never equals a 2-tuple, so it always "
    "interpolates, and a bilinear resize to the same size (align_corners=False) is the identity",
    "rtdepth.models.predict.x_resize_depth__mutmut_39": "align_corners=None is bilinear's default, False",
    "rtdepth.models.predict.x_resize_depth__mutmut_43": "align_corners left out is bilinear's default, False",
    "rtdepth.models.predict.x_model_device__mutmut_1": "every tensor is on the CPU on this machine, which is the "
    "fallback device (a GPU run would tell them apart)",
    "rtdepth.models.predict.x_predict_batch__mutmut_16": "to(None) keeps the device: the result is already on "
    "the CPU, the image's device here",
    # models/canonical.py: the focal's dtype and device follow the depth's by type promotion and on the CPU
    **{f"rtdepth.models.canonical.x__as_focal__mutmut_{k}": "the focal tensor's dtype/device left to torch: a "
       "float depth times it promotes to the depth's dtype, and every tensor is on the CPU here"
       for k in (11, 12, 14, 15)},
    "rtdepth.slam.errors.x_rpe__mutmut_47": _EVO_DEFAULT,  # all_pairs=None
    "rtdepth.slam.errors.x_rpe__mutmut_50": _EVO_DEFAULT,  # delta_unit left out
    "rtdepth.slam.errors.x_rpe__mutmut_51": _EVO_DEFAULT,  # all_pairs left out
}
_G = "rtdepth.slam.geometry.x_"
_FLOAT = ("the float64 cast dropped: every later step divides by or multiplies with a float64 K/mean/norm, so "
          "integer or float32 input gives the same float64 values (NumPy 2 promotion)")
_RESHAPE = "NumPy takes any negative size in reshape as the one unknown dimension (-2 acts as -1)"
_NEVER = "the two sides are never equal for this input: {}"
_AS_NONE = "astype/asarray/zeros/linspace with dtype None give float64, the dtype it names"
EQUIVALENT.update({
    **{f"{_G}{f}__mutmut_{n}": _FLOAT for f, ns in (("backproject", (7, 9, 16, 18)), ("project", (7, 9)),
                                                     ("rodrigues_to_matrix", (4, 6, 53, 55)),
                                                     ("umeyama", (4, 6, 9, 11))) for n in ns},
    **{f"{_G}{f}__mutmut_{n}": _RESHAPE for f, n in (("backproject", 11), ("backproject", 20), ("project", 11))},
    "rtdepth.route.cache.xǁFrameCacheǁsubset__mutmut_3": "torch.as_tensor of Python ints or a long tensor is long",
    "rtdepth.route.cache.xǁFrameCacheǁsubset__mutmut_5": "torch.as_tensor of Python ints or a long tensor is long",
    **{f"rtdepth.route.cache.x_valid_pixels__mutmut_{n}": "meta.get's default None is replaced by the `or` fallback,"
       " the same value as the default it drops" for n in (9, 11, 21, 23)},
    **{f"rtdepth.route.cache.x_valid_pixels__mutmut_{n}": 'float("INF") is float("inf") (case-insensitive)'
       for n in (28, 31)},
    **{f"rtdepth.route.cache.xǁFrameCacheǁload__mutmut_{n}": (
        "what save() writes (CPU tensors, lists, strings, numbers) loads the same on CPU and under the "
        "weights-only unpickler") for n in (3, 4, 6, 7, 10)},
    **{f"rtdepth.route.cache.x_frame_stats__mutmut_{n}": (
        "the count as float32 is exact below 2^24 valid pixels (a 4096×4096 frame) and stack promotes it to "
        "float64") for n in (4, 6)},
    **{f"rtdepth.losses.x_prepare_inputs__mutmut_{n}": "a [B,1,H,W] tensor's shape[2:] is its shape[-2:]"
       for n in (27, 30)},
    **{f"rtdepth.losses.x_prepare_inputs__mutmut_{n}": "F.interpolate's align_corners defaults to False (None)"
       for n in (41, 45)},
    "rtdepth.route.grpo.x__valid__mutmut_27": ("a bool mask multiplies like its 0/1 floats and sums to the same "
                                               "count"),
    "rtdepth.route.grpo.x_rank_reward_table__mutmut_34": "one entry more is computed and sliced off by [:num_experts]",
    **{f"rtdepth.route.grpo.x_rank_reward_table__mutmut_{n}": "torch.tensor of Python floats is float32 (the default "
       "dtype) anyway" for n in (40, 42)},
    "rtdepth.route.grpo.x_rank_rewards__mutmut_24": 'float("INF") is float("inf") (case-insensitive)',
    **{f"rtdepth.metrics.temporal.x_{f}__mutmut_{n}": _FLOAT for f, ns in (
        ("_check_pair", (3, 5)), ("flicker_sums", (82, 83))) for n in ns},
    "rtdepth.metrics.depth.x_depth_sums__mutmut_30": ("an empty record's log mean is never read: merging weighs it "
                                                      "by its count 0 and finalising an empty record gives NaN"),
    **{f"rtdepth.metrics.depth.x_merge_depth_sums__mutmut_{n}": (
        "log_mean/log_m2 are overwritten (Chan's formula, or 0 when empty) right after the plain sums")
       for n in (11, 12, 13, 14)},
    "rtdepth.metrics.accumulator.xǁMetricAccumulatorǁcompute__mutmut_4": (
        "an empty image's row is all NaN (skipped by the NaN-mean) and adds 0 to n_valid"),
    **{f"rtdepth.metrics.accumulator.xǁMetricAccumulatorǁcompute__mutmut_{n}": (
        "n_valid is dropped by the key filter and recomputed below either way") for n in (15, 16)},
    "rtdepth.metrics.accumulator.xǁMetricAccumulatorǁ_update_one__mutmut_22": (
        "without structure metrics the structure total is never read"),
    **{f"rtdepth.metrics.structure.x_structure_sums__mutmut_{n}": (
        "an empty image's structure record is never pooled (the accumulator returns before merging it) and "
        "finalising it gives NaN for every ratio (each has a zero count below it)")
       for n in (15, 18, 21, 27, 33, 39, 42, 43, 44, 45, 46)},
    "rtdepth.metrics.structure.x_structure_sums__mutmut_54": ("the safe denominator is only read outside the valid "
                                                              "pixels, where nothing is counted"),
    **{f"rtdepth.metrics.structure.x_structure_sums__mutmut_{n}": (
        "the Sobel's ksize (3 is OpenCV's default) or border (only interior pixels are read) dropped: same values")
       for n in (165, 167, 172, 174, 186, 191, 193)},
    **{f"rtdepth.metrics.edges.x_{f}__mutmut_{n}": r for f, ns, r in (
        ("gaussian_kernel1d", (10, 13), "integer offsets give the same float64 weights after exp(−x²/2σ²)"),
        ("erode3", (3,), "OpenCV's default structuring element is the 3×3 rectangle"),
        ("dilate3", (3,), "OpenCV's default structuring element is the 3×3 rectangle"),
        ("erode3", (4, 8), "the default border type is BORDER_CONSTANT, with the borderValue 0 given"),
        ("dilate3", (4, 8), "the default border type is BORDER_CONSTANT, with the borderValue 0 given"),
        ("dilate3", (5, 9), "dilation's default border value is the minimum, 0 for a 0/1 mask, as given"),
        ("erode3", (10,), "a float64 0/1 mask erodes to the same 0/1 values, cast to bool after"),
        ("dilate3", (10,), "a float64 0/1 mask dilates to the same 0/1 values, cast to bool after"),
        ("canny", (5, 7), "a float image is float64 already; the later np.where/Sobel compute in float64"),
        ("canny", (25, 27), "the masks it is given are bool already"),
        ("canny", (59, 65, 75, 81), "Sobel's default ksize is 3"),
        ("canny", (105, 106, 107, 108), "np.errstate only decides whether NumPy warns: the values are the same"),
    ) for n in ns},
    "rtdepth.metrics.structure.x__f1__mutmut_7": ("with no predicted edge no gt edge is matched either: recall 0 "
                                                 "makes F1 0 whatever the precision"),
    "rtdepth.metrics.structure.x_crop_map__mutmut_7": "a 2-D map has no leading axes: the reshape is to its own shape",
    "rtdepth.metrics.align.x_fit_scale_shift__mutmut_22": ("Σ (p − p̄) = 0, so Σ (p − p̄)(y + ȳ) = Σ (p − p̄)(y − ȳ): "
                                                           "the same scale"),
    "rtdepth.metrics.temporal.x__bilinear__mutmut_4": "the samples are inside [0, W − 1]: the lower clip never binds",
    "rtdepth.metrics.temporal.x_flicker_sums__mutmut_98": "a 4×4 matrix's [:3, 3:5] is its [:3, 3:4]",
    **{f"rtdepth.metrics.temporal.x_flicker_sums__mutmut_{n}": "np.errstate only decides whether NumPy warns: "
       "the values are the same" for n in (105, 106, 107, 108)},
    "rtdepth.metrics.temporal.x_flicker_sums__mutmut_102": ("a warped depth of exactly 1e-6 m is not among the "
                                                            "inputs' values: > and >= agree"),
    **{f"rtdepth.metrics.temporal.x_finalize_flicker__mutmut_{n}": 'float("NAN") is float("nan")'
       for n in (17,)},
    "rtdepth.losses.x_interior_valid__mutmut_44": "−maxpool(−mask) of a 0/1 mask is 0 or 1: > 0.5 and >= 0.5 agree",
    "rtdepth.losses.x_berhu_loss__mutmut_36": "at |e| = c the two branches are equal: (c² + c²)/(2c) = c",
    **{f"rtdepth.perception.degradations.x_{f}__mutmut_{n}": _AS_NONE for f, ns in (
        ("prior_depth", (7, 11)), ("camera_motion_blur", (30,)), ("sensor_noise", (2,)), ("low_light", (13,)),
        ("transmission", (5,)), ("line_kernel", (75, 77))) for n in ns},
    "rtdepth.perception.degradations.x_disk_kernel__mutmut_32": (
        "the coverage counts (integers ≤ 64) are exact in float32 and float64; the normalised kernel is rounded to "
        "float32 at the end either way"),
    **{f"rtdepth.perception.degradations.x_camera_motion_blur__mutmut_{n}": (
        "the pixel grid as int64 instead of float64: inv(K) (float64) times it gives the same float64 rays")
       for n in (45, 47, 49, 51)},
    **{f"rtdepth.perception.degradations.x_line_kernel__mutmut_{n}": (
        "the clip never binds: the samples lie within ±L/2 (strictly inside) of the centre of a kernel of odd size "
        "≥ L, so every nearest pixel is in [0, size − 1]") for n in (41, 42, 54, 58, 59, 71)},
    "rtdepth.perception.degradations.x_line_kernel__mutmut_23": (
        "one sample instead of two only for L·samples_per_px < 1.5, where both samples (at ±L/4 < 0.375 px) fall "
        "in the centre pixel anyway"),
    "rtdepth.perception.degradations.x_line_kernel__mutmut_84": "the kernel is normalised: adding 2 per sample cancels",
    "rtdepth.perception.degradations.x_disk_kernel__mutmut_28": "the pillbox is symmetric under transposition",
    "rtdepth.perception.degradations.x_disk_kernel__mutmut_38": (
        "a sample lies on the circle only if r²·256 is a sum of two odd squares (≡ 2 mod 8); none of the severity "
        "table's radii (1.2, 1.8, 2.6, 3.6, 5.0) gives one, so < and <= agree"),
    "rtdepth.perception.degradations.x_convolve__mutmut_16": "OpenCV flips both axes for any negative flip code",
    **{f"rtdepth.perception.degradations.x__finish__mutmut_{n}": (
        "np.clip already returned a new array: copying it again or not changes no value") for n in (2, 4, 13)},
    "rtdepth.perception.degradations.x_haze__mutmut_9": "astype copies by default (copy=True)",
    **{f"rtdepth.perception.degradations.x_haze__mutmut_{n}": (
        "the airlight as given (a float or floats) instead of float64: the blend I·t + A·(1 − t) with float64 t "
        "gives the same values") for n in (22, 24)},
    **{f"rtdepth.perception.degradations.x_{f}__mutmut_{n}": "unreachable: marked `pragma: no cover` (libjpeg "
       "does not fail on a valid array; the kind is checked before)" for f, ns in (("jpeg", (26, 27, 28, 29)),
                                                                                    ("_apply", (116,))) for n in ns},
    **{f"rtdepth.perception.degradations.x_check_image__mutmut_{n}": (
        "uint8 divided by a float32 scalar is float32 under NumPy 2's promotion, with or without dtype=")
       for n in (27, 30)},
    "rtdepth.perception.degradations.x_jpeg__mutmut_20": "cv2.imencode takes the extension case-insensitively",
    **{f"rtdepth.perception.degradations.x_camera_motion_blur__mutmut_{n}": (
        "a float32 pose product changes the flow below the float32 map coordinates cv2.remap is given (the "
        "float32-pose test gives identical output)") for n in (22, 24, 26, 28)},
    **{f"rtdepth.perception.degradations.x_{f}__mutmut_{n}": (
        "float32 instead of float64 intermediate: equal to float32 rounding, the output's own precision")
       for f, ns in (("camera_motion_blur", (60, 62)), ("rain", (6, 9))) for n in ns},
    "rtdepth.perception.degradations.x_camera_motion_blur__mutmut_82": "a 4×4 matrix's [:3, 3:5] is its [:3, 3:4]",
    **{f"rtdepth.perception.degradations.x_check_image__mutmut_{n}": (
        "the copy flag changes no value (the array is only read afterwards)") for n in (41, 43, 44)},
    **{f"rtdepth.perception.degradations.x_check_image__mutmut_{n}": (
        "the image's min/max are float32 values: none equals the double −1e-4 or 1 + 1e-4, so < and <= agree")
       for n in (54, 57)},
    "rtdepth.perception.degradations.x_convolve__mutmut_10": "OpenCV takes any negative ddepth as the source depth",
    "rtdepth.perception.degradations.x_rain__mutmut_8": "uniform draws in [0, 1) equal the density with probability 0",
    "rtdepth.perception.degradations.x_rain__mutmut_20": "cv2.GaussianBlur takes ksize None as (0, 0): from σ",
    "rtdepth.perception.degradations.x_rain__mutmut_42": "the streaks are a non-negative kernel over non-negative drops: "
                                                         "the lower clip never binds",
    "rtdepth.perception.degradations.x_degradation_params__mutmut_61": (
        "the airlight's lower clip binds only for a draw 37σ below its range: never"),
    f"{_G}sample_depth__mutmut_22": "np.zeros is float64 by default",
    f"{_G}sample_depth__mutmut_24": "np.zeros is float64 by default",
    f"{_G}orthonormalize__mutmut_7": "np.array copies by default (copy=True)",
    f"{_G}orthonormalize__mutmut_15": _NEVER.format("an SVD's U·Vᵀ is orthogonal, its determinant is ±1, never 0"),
    f"{_G}orthonormalize__mutmut_18": "dividing a column by −1 is multiplying it by −1",
    f"{_G}umeyama__mutmut_31": "Σ (x − μx) = 0, so adding μy instead of subtracting it leaves the covariance as is",
    f"{_G}umeyama__mutmut_39": "det(U), det(V) are ±1: their product and quotient have the same sign",
    f"{_G}umeyama__mutmut_42": _NEVER.format("det(U)·det(V) is ±1, never 0"),
    f"{_G}rotation_angle_deg__mutmut_5": "the trace of a 4×3 or 3×4 slice is the same three diagonal entries",
    f"{_G}rotation_angle_deg__mutmut_6": "the trace of a 4×3 or 3×4 slice is the same three diagonal entries",
    f"{_G}matrix_to_rodrigues__mutmut_20": ("arccos of a float64 near 1 is 0 or ≥ 1.5e-8 (1 − c ≥ 1.1e-16): θ is never "
                                           "exactly 1e-12, so < and <= agree"),
    f"{_G}matrix_to_rodrigues__mutmut_44": ("θ comes from arccos of a float64: π − θ = 1e-6 exactly is not among its "
                                           "values, so < and <= agree"),
    f"{_G}matrix_to_rodrigues__mutmut_47": "k is normalised at the return: scaling M by any positive factor cancels",
    f"{_G}matrix_to_rodrigues__mutmut_51": "k is normalised at the return: scaling M by any positive factor cancels",
    f"{_G}matrix_to_rodrigues__mutmut_62": "sign() is ±1: dividing by it is multiplying by it",
    f"{_G}matrix_to_rodrigues__mutmut_67": ("for a rotation near π, |k|² = Σ (R_ii + 1)/2 = 2 + cos θ = 1 ± 1e-12: "
                                           "multiplying by |k| instead of dividing changes the last bits only"),
})

CAUGHT = {"killed", "timeout", "caught by type check", "segfault"}


def _slug(module: str) -> str:
    return module.rstrip("/").replace("/", "_").removesuffix(".py")


def _mutmut_config(module: str, tests: list[str]) -> str:
    glob = f"src/rtdepth/{module}*" if module.endswith("/") else f"src/rtdepth/{module}"
    return "\n".join([
        "", "[tool.mutmut]",
        'source_paths = ["src"]',
        f"only_mutate = [{json.dumps(glob)}]",
        f"pytest_add_cli_args_test_selection = {json.dumps(tests)}",
        # no docstring examples (the module's own doctests are not in its test selection), quiet, no cache
        'pytest_add_cli_args = ["-p", "no:cacheprovider", "-o", "addopts=-q", "-m", "not slow"]',
        # each mutant's pytest forks from the process that ran the stats (its imports are warm); torch runs
        # one thread (OMP_NUM_THREADS=1), so the fork does not inherit a busy OpenMP pool
        'process_isolation = "fork"',
        "use_git_change_detection = false", ""])


def prepare(module: str, work: Path) -> None:
    """A scratch copy of the project whose pyproject tells mutmut what to mutate and which tests to run."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(REPO / "src", work / "src", ignore=ignore)
    shutil.copytree(REPO / "tests", work / "tests", ignore=ignore)
    text = (REPO / "pyproject.toml").read_text(encoding="utf-8")
    (work / "pyproject.toml").write_text(text + _mutmut_config(module, MODULES[module]), encoding="utf-8")


def collect(work: Path) -> dict[str, str]:
    """mutant name -> verdict, from the ``.meta`` files mutmut wrote next to the mutated sources."""
    from mutmut.stats import status_by_exit_code

    verdicts: dict[str, str] = {}
    for meta in sorted((work / "mutants").rglob("*.py.meta")):
        for name, code in json.loads(meta.read_text())["exit_code_by_key"].items():
            verdicts[name] = status_by_exit_code[code]
    return verdicts


_DIFFS = """
import json, sys
from mutmut.mutation.diff_apply import find_mutant, get_diff_for_mutant
out = {}
for name in json.loads(sys.argv[1]):
    d = get_diff_for_mutant(name, path=find_mutant(name).path)
    out[name] = "\\n".join(ln for ln in d.splitlines() if ln[:1] in "+-" and ln[:3] not in ("+++", "---"))
print(json.dumps(out))
"""


def diffs(work: Path, names: list[str]) -> dict[str, str]:
    """Each mutant's changed lines (``-`` original, ``+`` mutant), from mutmut's own diff, in one process."""
    if not names:
        return {}
    out = subprocess.run([sys.executable, "-c", _DIFFS, json.dumps(names)], cwd=work, capture_output=True,
                         text=True, env=_env(work), check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _env(work: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # the copy, not the repository
    env.update(OMP_NUM_THREADS=env.get("OMP_NUM_THREADS", "1"), HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1",
               HOME=str(work / "home"), MPLBACKEND="Agg")
    return env


def run_module(module: str, work: Path, children: int, budget_s: float | None = None, keep: bool = False,
               recheck: bool = False) -> dict:
    """mutmut over ``module`` in a fresh scratch copy (``keep``: continue the one in ``work``, whose verdicts
    mutmut keeps; ``recheck``: run only its uncaught mutants again, against the current tests); with
    ``budget_s``, stopped after that many seconds (the mutants not reached stay "not checked" and are left
    out of the score, which the table says)."""
    names: list[str] = []
    if recheck and (work / "mutants").is_dir():
        # the repository's current tests into the copy, fresh test-to-function stats, and only the mutants
        # that were not caught run again (explicitly named mutants are re-run; the others' verdicts stand)
        shutil.rmtree(work / "tests")
        shutil.copytree(REPO / "tests", work / "tests", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        (work / "mutants" / "mutmut-stats.json").unlink(missing_ok=True)
        names = sorted(n for n, v in collect(work).items() if v not in CAUGHT)
    elif not (keep and (work / "mutants").is_dir()):
        prepare(module, work)
    t0 = time.time()
    proc = subprocess.Popen([sys.executable, "-m", "mutmut", "run", "--max-children", str(children), *names],
                            cwd=work,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env(work),
                            start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=budget_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)  # mutmut and the workers it forked: their own session
        output, _ = proc.communicate()
    verdicts = collect(work)
    if not verdicts:
        raise RuntimeError(f"mutmut produced no verdicts for {module} (exit {proc.returncode}):\n{output[-3000:]}")
    counts: dict[str, int] = {}
    for v in verdicts.values():
        counts[v] = counts.get(v, 0) + 1
    survivors = diffs(work, sorted(n for n, v in verdicts.items() if v not in CAUGHT | {"not checked"}))
    return {"module": module, "tests": MODULES[module], "seconds": round(time.time() - t0, 1),
            "mutmut_exit": proc.returncode, "counts": counts, "total": len(verdicts),
            "survivors": {n: {"status": verdicts[n], "diff": d} for n, d in survivors.items()}}


def score(rec: dict) -> tuple[int, int, int, float]:
    """(caught, equivalent, non-equivalent checked, caught share of the non-equivalent checked mutants)."""
    caught = sum(c for v, c in rec["counts"].items() if v in CAUGHT)
    equivalent = sum(1 for n in rec["survivors"] if n in EQUIVALENT)
    live = rec["total"] - rec["counts"].get("not checked", 0) - equivalent
    return caught, equivalent, live, (caught / live if live else 1.0)


def _by_function(names: list[str]) -> str:
    """``rtdepth.x.y.x_f__mutmut_3`` ... -> ``f: 3, 7``; one entry per function (diffs in the JSON)."""
    groups: dict[str, list[str]] = {}
    for n in names:
        fn, _, num = n.rpartition("__mutmut_")
        groups.setdefault(fn.rsplit(".", 1)[-1].removeprefix("x_").replace("xǁ", "").replace("ǁ", "."), []).append(num)
    return "; ".join(f"`{fn}` {', '.join(sorted(nums, key=int))}" for fn, nums in groups.items())


def render(results: dict[str, dict], pending: list[str]) -> str:
    lines = [BEGIN, "", "Generated by `OMP_NUM_THREADS=1 nice -n 10 python benchmarks/mutation.py [MODULE ...] "
             f"[--budget-min M]` (mutmut {_mutmut_version()}, one worker, on {_machine()} shared with other "
             "jobs); the raw verdicts and each survivor's diff are in `benchmarks/results/mutation.json`. "
             "Score = caught / (checked − equivalent); caught = killed or timed out; *not checked*: not reached "
             "within the time budget (a partial run, left out of the score).", "",
             "| module | test files | mutants | caught | survived | no tests | equivalent | not checked | score "
             "| ≥ 90 % | minutes (last run) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|:-:|---:|"]
    for module, rec in results.items():
        caught, eq, live, sc = score(rec)
        c = rec["counts"]
        unchecked, no_tests = c.get("not checked", 0), c.get("no tests", 0)
        surv = rec["total"] - caught - eq - unchecked - no_tests
        tests = ", ".join(Path(t).name for t in rec["tests"])
        lines.append(f"| `{module}` | {tests} | {rec['total']} | {caught} | {surv} | {no_tests} | {eq} | "
                     f"{unchecked} | {100 * sc:.1f} % | {'yes' if sc >= GOAL else 'no'} | "
                     f"{rec['seconds'] / 60:.1f} |")
    for module in pending:
        lines.append(f"| `{module}` | {', '.join(Path(t).name for t in MODULES[module])} | pending | | | | | | | | |")
    lines += ["", "Survivors that are not equivalent (the gaps left: mutant numbers per function; `python -m "
              "mutmut show NAME` in the module's scratch copy prints one):", ""]
    for module, rec in results.items():
        live = [n for n in rec["survivors"] if n not in EQUIVALENT]
        if live:
            lines.append(f"- `{module}` ({len(live)}): " + _by_function(live))
    lines += ["", "Equivalent mutants (no input can tell them from the original), grouped by the reason:", ""]
    for module, rec in results.items():
        by_reason: dict[str, list[str]] = {}
        for n in rec["survivors"]:
            if n in EQUIVALENT:
                by_reason.setdefault(EQUIVALENT[n], []).append(n)
        for reason, names in by_reason.items():
            lines.append(f"- `{module}` {_by_function(names)}: {reason}")
    lines += ["", END]
    return "\n".join(lines)


def _mutmut_version() -> str:
    from importlib.metadata import version

    return version("mutmut")


def _machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        model = next(ln.split(":", 1)[1].strip() for ln in out.splitlines() if ln.startswith("Model name"))
    except (OSError, StopIteration):
        model = "unknown CPU"
    return f"{model}, {os.cpu_count()} cores"


def write_doc(results: dict[str, dict]) -> None:
    sys.path.insert(0, str(REPO / "benchmarks"))
    from doc_sections import write_section

    pending = [m for m in MODULES if m not in results]
    write_section(DOC, render(results, pending), BEGIN, END, title="# Testing\n")


def _load() -> dict[str, dict]:
    return json.loads(RESULTS.read_text()) if RESULTS.is_file() else {}


def _ordered(results: dict[str, dict]) -> dict[str, dict]:
    return dict(sorted(results.items(), key=lambda kv: list(MODULES).index(kv[0])))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("modules", nargs="*", help=f"keys of MODULES (default: all): {', '.join(MODULES)}")
    ap.add_argument("--work", type=Path, default=Path("/tmp/rtdepth-mutation"))
    ap.add_argument("--children", type=int, default=1, help="mutmut workers (default 1)")
    ap.add_argument("--budget-min", type=float, default=None,
                    help="stop each module after this many minutes (unreached mutants: 'not checked')")
    ap.add_argument("--keep", action="store_true",
                    help="continue an earlier run's scratch copy (its verdicts stand) instead of starting afresh")
    ap.add_argument("--recheck", action="store_true",
                    help="in an earlier run's scratch copy, re-run only the mutants not caught, with today's tests")
    ap.add_argument("--tables", action="store_true", help="only rewrite docs/TESTING.md from the JSON")
    args = ap.parse_args(argv)
    bad = [m for m in args.modules if m not in MODULES]
    if bad:
        print(f"error: unknown module(s) {bad}; known: {list(MODULES)}", file=sys.stderr)
        return 2
    from rtdepth.utils import write_bytes_atomic

    if not args.tables:
        for module in args.modules or list(MODULES):
            print(f"mutating {module} (tests: {' '.join(MODULES[module])}) ...", flush=True)
            budget = args.budget_min * 60 if args.budget_min else None
            rec = run_module(module, args.work / _slug(module), args.children, budget, args.keep, args.recheck)
            _, _, _, s = score(rec)
            print(f"  {rec['total']} mutants, {rec['counts']}, score {100 * s:.1f} %, {rec['seconds']:.0f} s",
                  flush=True)
            results = {**_load(), module: rec}  # another run may have added modules meanwhile
            write_bytes_atomic(RESULTS, (json.dumps(_ordered(results), indent=1) + "\n").encode())
    results = _ordered(_load())
    write_doc(results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
