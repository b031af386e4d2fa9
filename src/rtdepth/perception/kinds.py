"""The shipped degradation kinds as data: one :class:`~.registry.DegradationKind` row each (MAV-SLAM §4.2).

This table is the one place to add a degradation (docs/ARCHITECTURE.md): a row names its parameters per
severity, how it is applied (a pure function of :mod:`.degradations` or your own), its seeded random draws,
the classical assessor's rule and severity thresholds (on :func:`~.estimators.classical_features`) and the
classical restorer (:mod:`.classical_restore` or your own). ``degrade``, ``assess(..., "classical")``,
``restore``, ``rtdepth degrade --kind`` and the agents' ``restore_image`` schema all read the registry; the
measured ``auto`` choice in ``assets/perception_auto.json`` falls back to the row's ``auto`` for a kind it
has not measured. The row order is the shipped assessor's class order after ``clean``; a new kind goes at
the end (the shipped models keep their own label list in their ``config.json``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import classical_restore as R
from . import degradations as D
from .registry import DegradationKind, SeverityRule, register_kind
from .report import QualityReport


# --- the seeded random draws beside the severity table (rng = default_rng([seed, 7])) ----------------------
def _blur_angle(rng: np.random.Generator, shape: tuple[int, int], depth: np.ndarray | None,
                p: dict[str, Any]) -> dict[str, Any]:
    return {"angle": float(rng.uniform(0, 180))}


def _rain_angle(rng: np.random.Generator, shape: tuple[int, int], depth: np.ndarray | None,
                p: dict[str, Any]) -> dict[str, Any]:
    return {"angle": float(90 + rng.uniform(-20, 20))}


def _haze_draw(rng: np.random.Generator, shape: tuple[int, int], depth: np.ndarray | None,
               p: dict[str, Any]) -> dict[str, Any]:
    return {"beta": D.haze_beta(D.haze_depth(depth, shape), p["k"]),
            "airlight": [float(v) for v in np.clip(rng.uniform(0.75, 0.95) + rng.normal(0, 0.02, 3), 0, 1)],
            "depth_source": "sample" if depth is not None else "prior"}


def _nlmeans(x: np.ndarray, r: QualityReport) -> np.ndarray:
    return R.nlmeans(x)


def _enhance(x: np.ndarray, r: QualityReport) -> np.ndarray:
    return R.enhance_low_light(x)


def _dehaze(x: np.ndarray, r: QualityReport) -> np.ndarray:
    return R.dehaze(x)


def _blurred(f: dict[str, float]) -> bool:
    return f["laplacian_var"] < 0.0045


KINDS: tuple[DegradationKind, ...] = (
    DegradationKind(
        "noise", "Poisson shot noise at `peak` photons per unit intensity plus Gaussian read noise σ",
        tuple(dict(sigma=s, peak=p) for s, p in
              [(0.02, 1000.0), (0.035, 500.0), (0.05, 250.0), (0.07, 120.0), (0.10, 60.0)]),
        apply=lambda x, p, rng, d: D.sensor_noise(x, p["sigma"], p["peak"], rng), restore=_nlmeans,
        detect=lambda f: f["noise_sigma"] > 0.022, priority=20,
        severity=SeverityRule("noise_sigma", (0.039, 0.055, 0.078, 0.105)), function=D.sensor_noise),
    DegradationKind(
        "motion_blur", "a line kernel of length `length` px at a random angle",
        tuple(dict(length=v) for v in (4.0, 7.0, 10.0, 14.0, 19.0)), draw=_blur_angle,
        apply=lambda x, p, rng, d: D.motion_blur(x, p["length"], p["angle"]), restore=R.deblur,
        detect=lambda f: _blurred(f) and f["anisotropy"] > 0.5, priority=60,
        severity=SeverityRule("laplacian_var", (0.0022, 0.0014, 0.0009, 0.0007), decreasing=True),
        deconvolved=True, function=D.motion_blur),
    DegradationKind(
        "defocus", "an anti-aliased pillbox of radius `radius` px",
        tuple(dict(radius=v) for v in (1.2, 1.8, 2.6, 3.6, 5.0)),
        apply=lambda x, p, rng, d: D.defocus_blur(x, p["radius"]), restore=R.deblur,
        detect=_blurred, priority=70,
        severity=SeverityRule("laplacian_var", (0.001, 0.0005, 0.0002, 0.0001), decreasing=True),
        deconvolved=True, function=D.defocus_blur),
    DegradationKind(
        "low_light", "exposure × gamma, shot noise at exposure·peak photons and read noise",
        tuple(dict(exposure=e, gamma=g, peak=600.0, read_sigma=r) for e, g, r in
              [(0.55, 1.2, 0.004), (0.4, 1.35, 0.005), (0.28, 1.5, 0.006), (0.18, 1.7, 0.007),
               (0.10, 1.9, 0.008)]),
        apply=lambda x, p, rng, d: D.low_light(x, p["exposure"], p["gamma"], p["peak"], p["read_sigma"], rng),
        restore=_enhance, detect=lambda f: f["lum_p95"] < 0.45 and f["lum_mean"] < 0.25, priority=10,
        severity=SeverityRule("lum_mean", (0.16, 0.10, 0.06, 0.035), decreasing=True), auto="learned",
        function=D.low_light),
    DegradationKind(
        # optical depth at the median scene depth: beta = k / median(d) (scale-free across indoor/outdoor)
        "haze", "Koschmieder scattering with optical depth `k` at the median depth",
        tuple(dict(k=v) for v in (0.35, 0.7, 1.05, 1.45, 2.0)), draw=_haze_draw,
        apply=lambda x, p, rng, d: D.haze(x, D.haze_depth(d, x.shape[:2]), p["beta"], np.asarray(p["airlight"])),
        restore=_dehaze, detect=lambda f: f["dark_channel"] > 0.38, priority=30,
        severity=SeverityRule("dark_channel", (0.46, 0.55, 0.63, 0.69)), auto="learned", function=D.haze),
    DegradationKind(
        "rain", "slanted streaks screen-blended, then a veil",
        tuple(dict(density=d, length=l, veil=v) for d, l, v in
              [(0.004, 8.0, 0.04), (0.007, 11.0, 0.07), (0.011, 14.0, 0.10), (0.016, 17.0, 0.14),
               (0.022, 20.0, 0.18)]), draw=_rain_angle,
        apply=lambda x, p, rng, d: D.rain(x, p["density"], p["length"], p["angle"], p["veil"], rng),
        restore=R.derain, detect=lambda f: f["streaks"] > 0.06, priority=50,
        severity=SeverityRule("streaks", (0.08, 0.13, 0.19, 0.25)), function=D.rain),
    DegradationKind(
        "jpeg", "JPEG re-encoding at quality `quality` (OpenCV / libjpeg, 4:2:0)",
        tuple(dict(quality=q) for q in (45.0, 30.0, 18.0, 11.0, 6.0)),
        apply=lambda x, p, rng, d: D.jpeg(x, int(p["quality"])), restore=R.deblock,
        detect=lambda f: f["blockiness"] > 1.2, priority=40,
        severity=SeverityRule("blockiness", (1.55, 1.8, 2.3, 2.9)), function=D.jpeg),
)

for _kind in KINDS:
    register_kind(_kind)
