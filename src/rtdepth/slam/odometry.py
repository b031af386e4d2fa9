"""Odometry back-ends by name: the one place to add one (``rtdepth slam --odometry NAME``).

A back-end is an :class:`Odometry` record: a ``name``, a ``build(K, config, initial_pose)`` that returns the
tracker, and a one-line ``description``. The tracker has the interface of
:class:`~rtdepth.slam.vo.VisualOdometry`, which the :class:`~rtdepth.slam.run.SlamRunner` stages call:

- ``track(rgb, depth, timestamp) -> TrackResult`` — one step (pose, ok, inliers, the
  :class:`~rtdepth.slam.health.Reason` values, reliability and confidence);
- ``skip(reason, timestamp) -> TrackResult`` — a frame that cannot be tracked (unreadable);
- ``last_pose`` (4×4 camera-to-world of the last step) and ``trajectory``;
- optional ``reanchor(rgb, depth) -> bool`` — make the last tracked frame the keyframe with this image and depth
  (a change of depth source, ``SlamRunner.track(..., reference=...)``; without it the step is only tracked).

Shipped back-ends, variants of the ORB + PnP tracker as data: ``orb_icp`` (the default: ORB + PnP RANSAC, Open3D
ICP refinement, degeneracy-aware dense fallback, health checks), ``orb_pnp`` (the same without the refinement:
the plain ORB + PnP baseline of docs/SLAM.md, faster) and ``orb_icp_fast`` (ICP at half size, 500 features,
one-way matching: the real-time setting of ``benchmarks/slam_speed.py``). :func:`register_odometry` adds one;
``SlamConfig.odometry`` and the CLI's ``--odometry`` choices are read from this table.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from ..utils import Registry
from .vo import VisualOdometry, VOConfig

__all__ = ["DEFAULT_ODOMETRY", "Odometry", "build_odometry", "get_odometry", "odometry_names", "register_odometry"]

DEFAULT_ODOMETRY = "orb_icp"


@dataclass(frozen=True)
class Odometry:
    """One odometry back-end: ``build(K, config, initial_pose)`` returns a tracker (see the module docstring)."""

    name: str
    build: Callable[[np.ndarray, VOConfig, np.ndarray | None], Any]
    description: str = ""


_BACKENDS: Registry[Odometry] = Registry("odometry back-end")


def register_odometry(backend: Odometry) -> Odometry:
    """Add ``backend`` to the table (``_BACKENDS.registered(backend)`` is the ``with`` form, for tests)."""
    return _BACKENDS.add(backend)


def get_odometry(name: str) -> Odometry:
    """The back-end called ``name``; ``ValueError`` naming the registered ones otherwise."""
    return _BACKENDS.get(name)


def odometry_names() -> tuple[str, ...]:
    return _BACKENDS.names()


def build_odometry(name: str, K: np.ndarray, config: VOConfig, initial_pose: np.ndarray | None = None) -> Any:
    """The tracker of back-end ``name`` for intrinsics ``K``."""
    return get_odometry(name).build(K, config, initial_pose)


def _variant(**changes: Any) -> Callable[[np.ndarray, VOConfig, np.ndarray | None], VisualOdometry]:
    def build(K: np.ndarray, config: VOConfig, initial_pose: np.ndarray | None) -> VisualOdometry:
        return VisualOdometry(K, replace(config, **changes) if changes else config, initial_pose=initial_pose)

    return build


for _backend in (
    Odometry("orb_icp", _variant(), "ORB + PnP RANSAC, Open3D ICP refinement, dense fallback, health checks"),
    Odometry("orb_pnp", _variant(refine="none"), "ORB + PnP RANSAC only (no refinement): the plain baseline"),
    Odometry("orb_icp_fast", _variant(refine_scale=0.5, n_features=500, two_way=False, refine_iterations=(6, 3)),
             "ICP at half size, 500 ORB features, one-way matching (the real-time setting)"),
):
    register_odometry(_backend)
