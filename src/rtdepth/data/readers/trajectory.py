"""Timestamp association and pose look-up for time-stamped sequences (TUM RGB-D conventions).

- ``associate``: TUM's ``associate.py``: every pair (a, b) with ``|a − (b + offset)| < max_difference`` is
  a candidate; candidates are taken greedily by increasing difference (ties by a, then b), each timestamp
  used at most once; the result is sorted by a.
- ``quaternion_to_rotation``: unit quaternion (qx, qy, qz, qw) → 3×3 rotation.
- ``PoseTable.pose_at``: camera-to-world 4×4 at a time, interpolated (linear in translation, slerp in
  rotation) between the two ground-truth samples around it, or the nearest sample.
"""

from __future__ import annotations

import numpy as np


def associate(
    first: np.ndarray, second: np.ndarray, max_difference: float = 0.02, offset: float = 0.0
) -> list[tuple[int, int]]:
    """Indices ``(i, j)`` of matched timestamps ``first[i]`` ↔ ``second[j]`` (see the module docstring).

    Only pairs within ``max_difference`` are ever compared (sorted search), so long sequences stay fast.
    """
    a = np.asarray(first, dtype=np.float64).ravel()
    b = np.asarray(second, dtype=np.float64).ravel() + offset
    if max_difference <= 0:
        raise ValueError(f"max_difference must be > 0, got {max_difference}")
    order = np.argsort(b, kind="stable")
    b_sorted = b[order]
    lo = np.searchsorted(b_sorted, a - max_difference, side="left")
    hi = np.searchsorted(b_sorted, a + max_difference, side="right")
    counts = hi - lo
    ii = np.repeat(np.arange(a.size), counts)
    jj = order[np.concatenate([np.arange(l, h) for l, h in zip(lo, hi)])] if ii.size else np.zeros(0, int)
    diff = np.abs(a[ii] - b[jj])
    keep = diff < max_difference
    ii, jj, diff = ii[keep], jj[keep], diff[keep]
    used_a = np.zeros(a.size, dtype=bool)
    used_b = np.zeros(b.size, dtype=bool)
    matches = []
    for k in np.lexsort((b[jj], a[ii], diff)):
        i, j = int(ii[k]), int(jj[k])
        if not used_a[i] and not used_b[j]:
            used_a[i] = used_b[j] = True
            matches.append((i, j))
    matches.sort(key=lambda ij: (a[ij[0]], ij[0]))
    return matches


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of the quaternion ``q = (qx, qy, qz, qw)`` (normalised first)::

        R = [[1−2(y²+z²), 2(xy−zw),   2(xz+yw)],
             [2(xy+zw),   1−2(x²+z²), 2(yz−xw)],
             [2(xz−yw),   2(yz+xw),   1−2(x²+y²)]]
    """
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"quaternion must be 4 finite values, not all zero, got {q.tolist()}")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions at ``u`` ∈ [0, 1] (shortest arc)."""
    q0 = np.asarray(q0, dtype=np.float64) / np.linalg.norm(q0)
    q1 = np.asarray(q1, dtype=np.float64) / np.linalg.norm(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly parallel: normalised lerp is exact to rounding
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / np.sin(theta)


def pose_matrix(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """4×4 camera-to-world ``[[R(q), t], [0, 0, 0, 1]]``."""
    T = np.eye(4)
    T[:3, :3] = quaternion_to_rotation(q)
    T[:3, 3] = t
    return T


class PoseTable:
    """Ground-truth poses ``times [N]``, ``translations [N,3]``, ``quaternions [N,4]`` (qx, qy, qz, qw)."""

    def __init__(self, times: np.ndarray, translations: np.ndarray, quaternions: np.ndarray) -> None:
        order = np.argsort(np.asarray(times, dtype=np.float64), kind="stable")
        self.times = np.asarray(times, dtype=np.float64)[order]
        self.translations = np.asarray(translations, dtype=np.float64).reshape(-1, 3)[order]
        self.quaternions = np.asarray(quaternions, dtype=np.float64).reshape(-1, 4)[order]

    def __len__(self) -> int:
        return self.times.size

    def pose_at(self, t: float, tolerance: float, mode: str = "interpolate") -> tuple[np.ndarray | None, str]:
        """``(pose, how)`` at time ``t``; ``how`` is ``"interpolated"``, ``"nearest"`` or ``"none"``.

        ``mode="interpolate"``: when samples t0 ≤ t ≤ t1 exist with ``t − t0 ≤ tolerance`` and
        ``t1 − t ≤ tolerance``, translation is linear and rotation slerped at u = (t − t0)/(t1 − t0);
        otherwise (e.g. at the ends of the trajectory) the nearest sample within ``tolerance``.
        ``mode="nearest"``: the nearest sample within ``tolerance``. No sample close enough: ``None``.
        """
        if mode not in ("interpolate", "nearest"):
            raise ValueError(f"pose mode must be 'interpolate' or 'nearest', got {mode!r}")
        n = self.times.size
        if n == 0:
            return None, "none"
        k = int(np.searchsorted(self.times, t, side="left"))
        if mode == "interpolate" and k < n and self.times[k] == t:
            return pose_matrix(self.translations[k], self.quaternions[k]), "interpolated"
        if mode == "interpolate" and 0 < k < n:
            t0, t1 = self.times[k - 1], self.times[k]
            if t - t0 <= tolerance and t1 - t <= tolerance:
                u = (t - t0) / (t1 - t0)
                trans = (1 - u) * self.translations[k - 1] + u * self.translations[k]
                quat = slerp(self.quaternions[k - 1], self.quaternions[k], u)
                return pose_matrix(trans, quat), "interpolated"
        near = [i for i in (k - 1, k) if 0 <= i < n]
        best = min(near, key=lambda i: abs(self.times[i] - t))
        if abs(self.times[best] - t) <= tolerance:
            return pose_matrix(self.translations[best], self.quaternions[best]), "nearest"
        return None, "none"
