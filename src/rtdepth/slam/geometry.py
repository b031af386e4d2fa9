"""Pure geometry for odometry: back-projection, SE(3) algebra, Umeyama alignment.

Conventions: poses are camera-to-world 4×4 (OpenCV camera axes: x right, y down, z forward); ``K`` is the
3×3 pinhole matrix; depth is z-depth in metres with 0 marking an invalid pixel.
"""

from __future__ import annotations

import numpy as np


def check_K(K: np.ndarray) -> np.ndarray:
    """``K`` as a float64 3×3 pinhole matrix with positive focal lengths, else a ``ValueError``."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all():
        raise ValueError(f"K must be a finite 3x3 intrinsic matrix, got shape {K.shape}")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"K must have positive focal lengths, got fx={K[0, 0]}, fy={K[1, 1]}")
    return K


def check_pose(T: np.ndarray, name: str = "pose") -> np.ndarray:
    """``T`` as a float64 4×4 rigid transform (finite, last row ``[0 0 0 1]``), else a ``ValueError``."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"{name} must be a finite 4x4 matrix, got shape {T.shape}")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def backproject(uv: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels ``uv [N,2]`` (x, y) with depths ``z [N]`` → camera points ``[N,3]``:
    ``X = (u − cx)·z / fx``, ``Y = (v − cy)·z / fy``, ``Z = z``."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    z = np.asarray(z, dtype=np.float64).reshape(-1)
    x = (uv[:, 0] - K[0, 2]) * z / K[0, 0]
    y = (uv[:, 1] - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1)


def project(P: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera points ``[N,3]`` → pixels ``[N,2]``: ``u = fx·X/Z + cx``, ``v = fy·Y/Z + cy``."""
    P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
    z = P[:, 2]
    return np.stack([K[0, 0] * P[:, 0] / z + K[0, 2], K[1, 1] * P[:, 1] / z + K[1, 2]], axis=1)


def sample_depth(depth: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Depth at the nearest pixel of each ``uv [N,2]`` (0 outside the image)."""
    H, W = depth.shape
    x = np.rint(uv[:, 0]).astype(np.int64)
    y = np.rint(uv[:, 1]).astype(np.int64)
    inside = (x >= 0) & (x < W) & (y >= 0) & (y < H)
    out = np.zeros(len(uv), dtype=np.float64)
    out[inside] = depth[y[inside], x[inside]]
    return out


def transform_points(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``T [4,4]`` applied to points ``P [N,3]``: ``R·p + t``."""
    return P @ T[:3, :3].T + T[:3, 3]


def inverse(T: np.ndarray) -> np.ndarray:
    """The inverse of a rigid transform: ``[Rᵀ, −Rᵀt]``."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def orthonormalize(T: np.ndarray) -> np.ndarray:
    """``T`` with its rotation block projected onto SO(3) (nearest rotation, ``U Vᵀ`` of its SVD), removing the
    drift from orthogonality that long chains of products accumulate."""
    T = np.array(T, dtype=np.float64, copy=True)
    U, _, Vt = np.linalg.svd(T[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    T[:3, :3] = R
    T[3] = (0.0, 0.0, 0.0, 1.0)
    return T


def rotation_angle_deg(R: np.ndarray) -> float:
    """The angle of rotation ``R`` in degrees: ``acos((tr R − 1) / 2)``."""
    c = (np.trace(R[:3, :3]) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def motion_size(T: np.ndarray) -> tuple[float, float]:
    """``(translation in m, rotation in degrees)`` of a rigid transform."""
    return float(np.linalg.norm(T[:3, 3])), rotation_angle_deg(T)


def rodrigues_to_matrix(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """A 4×4 transform from an axis-angle ``rvec`` (Rodrigues' formula) and a translation ``tvec``."""
    rvec = np.asarray(rvec, dtype=np.float64).reshape(3)
    theta = np.linalg.norm(rvec)
    if theta < 1e-12:
        R = np.eye(3)
    else:
        k = rvec / theta
        Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * Kx @ Kx
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(tvec, dtype=np.float64).reshape(3)
    return T


def matrix_to_rodrigues(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(rvec, tvec)`` of a rigid transform (the inverse of :func:`rodrigues_to_matrix`)."""
    R = T[:3, :3]
    theta = np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    if theta < 1e-12:
        return np.zeros(3), T[:3, 3].copy()
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.pi - theta < 1e-6:  # near π the antisymmetric part vanishes: use the symmetric part
        M = (R + np.eye(3)) / 2.0
        k = np.sqrt(np.clip(np.diag(M), 0, None))
        k = k * np.sign(w + (w == 0))
        return theta * k / np.linalg.norm(k), T[:3, 3].copy()
    return theta * w / (2.0 * np.sin(theta)), T[:3, 3].copy()


def umeyama(x: np.ndarray, y: np.ndarray, with_scale: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares similarity ``y ≈ s·R·x + t`` between point sets ``x, y [N,3]`` (Umeyama, PAMI 1991).

    With ``μ, σ²`` the means and the variance of ``x`` and ``Σ = (1/N)·Σᵢ (yᵢ−μ_y)(xᵢ−μ_x)ᵀ = U D Vᵀ``:
    ``R = U S Vᵀ`` with ``S = diag(1, 1, det(U)·det(V))``, ``s = tr(D S) / σ²_x`` (1 without scale),
    ``t = μ_y − s R μ_x``. Returns ``(R, t, s)``.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"umeyama needs two [N,3] point sets of the same shape, got {x.shape} and {y.shape}")
    if len(x) < 3:
        raise ValueError(f"umeyama needs at least 3 points, got {len(x)}")
    mx, my = x.mean(0), y.mean(0)
    xc, yc = x - mx, y - my
    cov = yc.T @ xc / len(x)
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    var_x = (xc**2).sum() / len(x)
    s = float(np.trace(np.diag(D) @ S) / var_x) if with_scale else 1.0
    t = my - s * R @ mx
    return R, t, s
