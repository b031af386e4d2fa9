"""The camera of the predict contract: pinhole intrinsics given by the user, or the one assumed camera.

Every caller that asks for depth (predict, eval, serve and its stream, route experts, the temporal filter, the
agents' tools, SLAM's depth source) describes the camera with one :class:`Camera`:

- ``fx`` (with optional ``fy``, ``cx``, ``cy``) in pixels of the image it is used with; missing ``fy`` = ``fx``,
  missing principal point = the image centre ``((W − 1)/2, (H − 1)/2)`` (pixel centres at integers);
- or a horizontal field of view ``fov`` in degrees: ``fx = fy = (W / 2) / tan(fov / 2)``
  (:func:`focal_from_fov`, the one focal-from-field-of-view formula of rtdepth);
- or nothing: the **assumed** camera, a :data:`DEFAULT_FOV` = 60° horizontal field of view. ``assumed`` is
  set so that every output can say that the intrinsics were not given.

A camera is resolution-free until :meth:`Camera.focal` / :meth:`Camera.K` are given the image's size; a camera
made from ``fx`` is meant for images of the size it was measured at. Non-finite or non-positive values are
refused by :func:`make_camera` with an :class:`~rtdepth.utils.OptionError` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..utils import OptionError, check_finite

__all__ = ["Camera", "DEFAULT_FOV", "assumed_camera", "camera_from_K", "focal_from_fov", "intrinsics_from_fov",
           "make_camera"]

#: horizontal field of view (degrees) of the assumed camera when none is given
DEFAULT_FOV = 60.0


def focal_from_fov(fov_degrees: float, width: float) -> float:
    """Focal length in pixels of a pinhole camera ``width`` pixels wide with horizontal field of view ``fov``:
    ``f = (W / 2) / tan(fov / 2)``.

    >>> round(focal_from_fov(90.0, 640), 6)
    320.0
    """
    fov = float(fov_degrees)
    if not (math.isfinite(fov) and 0.0 < fov < 180.0):
        raise ValueError(f"field of view must lie in (0, 180) degrees, got {fov}")
    return 0.5 * float(width) / math.tan(math.radians(fov) / 2.0)


def intrinsics_from_fov(width: int, height: int, fov_deg: float) -> np.ndarray:
    """``K`` for a horizontal field of view: ``fx = fy`` = :func:`focal_from_fov`, principal point at the centre."""
    f = focal_from_fov(fov_deg, width)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]], dtype=np.float64)


@dataclass(frozen=True)
class Camera:
    """Intrinsics in pixels of the input image (see the module docstring); ``assumed`` marks the default camera."""

    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    fov: float | None = None
    assumed: bool = False

    def focal(self, width: int) -> float:
        """``fx`` in pixels of an image ``width`` pixels wide (from ``fov`` when ``fx`` is not given)."""
        if self.fx is not None:
            return float(self.fx)
        return focal_from_fov(self.fov if self.fov is not None else DEFAULT_FOV, width)

    def K(self, width: int, height: int) -> np.ndarray:
        """The 3×3 intrinsics for an image of ``width × height`` pixels."""
        if self.fx is None:
            return intrinsics_from_fov(width, height, self.fov if self.fov is not None else DEFAULT_FOV)
        fy = self.fx if self.fy is None else self.fy
        cx = (width - 1) / 2.0 if self.cx is None else self.cx
        cy = (height - 1) / 2.0 if self.cy is None else self.cy
        return np.array([[self.fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    def describe(self) -> dict[str, Any]:
        """What the outputs report: ``source`` (given / assumed) and the values."""
        if self.fx is not None:
            return {"source": "given", "fx": self.fx, "fy": self.fy if self.fy is not None else self.fx,
                    "cx": self.cx if self.cx is not None else "image centre",
                    "cy": self.cy if self.cy is not None else "image centre"}
        return {"source": "assumed" if self.assumed else "given", "horizontal_fov_deg":
                self.fov if self.fov is not None else DEFAULT_FOV, "principal_point": "image centre"}


def assumed_camera() -> Camera:
    """The camera used when none is given: :data:`DEFAULT_FOV` horizontal field of view, centred."""
    return Camera(fov=DEFAULT_FOV, assumed=True)


def make_camera(fx: float | None = None, fy: float | None = None, cx: float | None = None,
                cy: float | None = None, fov: float | None = None) -> Camera:
    """Validate intrinsics options: ``fx`` (with optional fy, cx, cy) or ``fov``, not both; none → assumed.

    Raises :class:`~rtdepth.utils.OptionError` naming the field for a non-finite value, a focal length that is
    not positive, a field of view outside (0, 180) degrees, or a centre / ``fy`` without ``fx``.
    """
    for name, value in (("fx", fx), ("fy", fy), ("cx", cx), ("cy", cy), ("fov", fov)):
        if value is not None:
            check_finite(name, value)
    if fx is None and any(v is not None for v in (fy, cx, cy)):
        raise OptionError("{fy}/{cx}/{cy} need {fx} (or give {fov} alone)")
    if fx is not None and fov is not None:
        raise OptionError("give either {fx}/{fy}/{cx}/{cy} or {fov}, not both")
    if fx is not None and fx <= 0:
        raise OptionError("{fx} must be a positive number of pixels, got %s", fx)
    if fy is not None and fy <= 0:
        raise OptionError("{fy} must be a positive number of pixels, got %s", fy)
    if fov is not None and not 0 < fov < 180:
        raise OptionError("{fov} must lie in (0, 180) degrees, got %s", fov)
    if fx is None and fov is None:
        return assumed_camera()
    return Camera(fx=None if fx is None else float(fx), fy=None if fy is None else float(fy),
                  cx=None if cx is None else float(cx), cy=None if cy is None else float(cy),
                  fov=None if fov is None else float(fov))


def camera_from_K(K: Any) -> Camera:
    """The :class:`Camera` of a 3×3 intrinsics matrix (a sample's ``K``, a sequence's intrinsics)."""
    K = np.asarray(K.detach().cpu() if hasattr(K, "detach") else K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be 3x3, got shape {K.shape}")
    return make_camera(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
