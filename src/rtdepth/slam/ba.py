"""Least-squares pose refinement on feature matches (scipy): the two-view, two-way reprojection problem.

With matches ``(u_k, X_k)`` of keyframe pixels and their back-projected points and ``(u_c, X_c)`` of the
current frame, the pose ``T = T_cur←kf`` (6 parameters: axis-angle ``ω`` and ``t``) minimises

    Σ ρ(‖π(K·T·X_k) − u_c‖²) + Σ ρ(‖π(K·T⁻¹·X_c) − u_k‖²)

(``ρ`` the Huber loss with a ``f_scale`` pixel threshold): reprojection errors in both images, so that depth
from both frames constrains the translation (one-way PnP trades rotation against translation on small
baselines). Points without depth in a frame contribute only to the other direction.
"""

from __future__ import annotations

import numpy as np

from .geometry import inverse, matrix_to_rodrigues, project, rodrigues_to_matrix, transform_points


def two_way_residuals(x: np.ndarray, K: np.ndarray, X_kf: np.ndarray, uv_cur: np.ndarray, X_cur: np.ndarray,
                      uv_kf: np.ndarray) -> np.ndarray:
    """Stacked reprojection residuals (pixels) of both directions for the pose vector ``x = [ω, t]``."""
    T = rodrigues_to_matrix(x[:3], x[3:])
    parts = []
    if len(X_kf):
        P = transform_points(T, X_kf)
        z = np.maximum(P[:, 2], 1e-6)
        parts.append((project(np.column_stack([P[:, :2], z]), K) - uv_cur).ravel())
    if len(X_cur):
        Q = transform_points(inverse(T), X_cur)
        z = np.maximum(Q[:, 2], 1e-6)
        parts.append((project(np.column_stack([Q[:, :2], z]), K) - uv_kf).ravel())
    return np.concatenate(parts) if parts else np.zeros(0)


def refine_two_way(T_cur_kf: np.ndarray, K: np.ndarray, X_kf: np.ndarray, uv_cur: np.ndarray,
                   X_cur: np.ndarray, uv_kf: np.ndarray, f_scale: float = 1.0, max_nfev: int = 30) -> np.ndarray:
    """Minimise :func:`two_way_residuals` from ``T_cur_kf`` (Levenberg–Marquardt-like trust region, Huber);
    returns the refined ``T_cur←kf``.

    Matches with a non-finite point or pixel are dropped first; when the start pose is not finite, fewer than
    3 matches remain, or the solver fails or returns a non-finite pose, ``T_cur_kf`` is returned unchanged
    (the caller's PnP pose), never an exception."""
    T_cur_kf = np.asarray(T_cur_kf, dtype=np.float64)
    if not np.isfinite(T_cur_kf).all():
        return T_cur_kf
    keep_kf = np.isfinite(X_kf).all(axis=1) & np.isfinite(uv_cur).all(axis=1)
    keep_cur = np.isfinite(X_cur).all(axis=1) & np.isfinite(uv_kf).all(axis=1)
    X_kf, uv_cur, X_cur, uv_kf = X_kf[keep_kf], uv_cur[keep_kf], X_cur[keep_cur], uv_kf[keep_cur]
    if len(X_kf) + len(X_cur) < 3:
        return T_cur_kf
    rvec, tvec = matrix_to_rodrigues(T_cur_kf)
    x0 = np.concatenate([rvec, tvec])
    from scipy.optimize import least_squares  # the slam extra

    try:
        res = least_squares(two_way_residuals, x0, args=(K, X_kf, uv_cur, X_cur, uv_kf), loss="huber",
                            f_scale=f_scale, max_nfev=max_nfev, method="trf", x_scale="jac")
    except (ValueError, np.linalg.LinAlgError):  # e.g. residuals not finite at the start point
        return T_cur_kf
    if not np.isfinite(res.x).all():
        return T_cur_kf
    return rodrigues_to_matrix(res.x[:3], res.x[3:])
