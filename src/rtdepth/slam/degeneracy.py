"""Degeneracy of dense point-to-plane odometry (a texture-less wall) and solution remapping.

Point-to-plane ICP on a frame with camera points ``p_i`` and normals ``n_i`` has, for a right perturbation
``δ = [ω, t]`` of the pose (``p' = exp(δ)·p``), the residual Jacobian rows ``J_i = [p_i × n_i, n_i]`` and the
Gauss–Newton information ``H = Σ J_iᵀ J_i / N``. The rotation columns are divided by the median depth ``s``
so that both halves are in metres (``δ_s = [s·ω, t]``). A single plane leaves three eigenvalues of ``H`` at
zero (the two in-plane translations and the rotation about the normal): the optimiser slides freely along
them and the trajectory drifts. Directions whose eigenvalue is below ``ratio × λ_max`` are *degenerate*.

Solution remapping (Zhang, Kaess & Singh, "On degeneracy of optimization-based state estimation problems",
ICRA 2016): keep the dense solution only along the well-constrained eigenvectors ``V_c`` and the prediction
along the rest, ``δ_s' = V_c V_cᵀ δ_s`` with ``δ = log(T_pred⁻¹ · T_dense)``.
"""

from __future__ import annotations

import numpy as np

from .geometry import inverse, matrix_to_rodrigues, rodrigues_to_matrix


def plane_information(depth: np.ndarray, K: np.ndarray, step: int = 2,
                      max_jump: float = 0.2) -> tuple[np.ndarray, float, int]:
    """``(H [6,6], s, n)``: the scaled point-to-plane information of ``depth`` (m, 0 invalid) seen with ``K``
    (sampled every ``step`` pixels), its median depth ``s`` and the number of points used. Normals are the
    cross product of the point map's central differences; pixels at a depth discontinuity (a neighbour more
    than ``max_jump`` × the depth away) are skipped."""
    if depth.ndim != 2:
        raise ValueError(f"depth must be [H,W], got shape {depth.shape}")
    d = np.asarray(depth, dtype=np.float64)[::step, ::step]
    d = np.where(np.isfinite(d), d, 0.0)
    H, W = d.shape
    if H < 3 or W < 3:
        return np.zeros((6, 6)), 0.0, 0
    fx, fy = K[0, 0] / step, K[1, 1] / step
    cx, cy = (K[0, 2] + 0.5) / step - 0.5, (K[1, 2] + 0.5) / step - 0.5
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    P = np.dstack([(u - cx) / fx * d, (v - cy) / fy * d, d])
    dx = P[1:-1, 2:] - P[1:-1, :-2]
    dy = P[2:, 1:-1] - P[:-2, 1:-1]
    c = d[1:-1, 1:-1]
    ok = (c > 0) & (d[1:-1, 2:] > 0) & (d[1:-1, :-2] > 0) & (d[2:, 1:-1] > 0) & (d[:-2, 1:-1] > 0)
    ok &= (np.abs(dx[..., 2]) < max_jump * c) & (np.abs(dy[..., 2]) < max_jump * c)
    n = np.cross(dx, dy)
    norm = np.linalg.norm(n, axis=2)
    ok &= norm > 1e-12
    if ok.sum() < 6:
        return np.zeros((6, 6)), 0.0, int(ok.sum())
    n = n[ok] / norm[ok][:, None]
    p = P[1:-1, 1:-1][ok]
    s = float(np.median(p[:, 2]))
    J = np.hstack([np.cross(p, n) / s, n])
    return J.T @ J / len(J), s, len(J)


def degenerate_directions(H: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray, float]:
    """``(eigenvalues ascending, constrained eigenvectors [6,k], λ_min/λ_max)``: the eigenvectors of ``H``
    whose eigenvalue is at least ``ratio × λ_max``."""
    ev, V = np.linalg.eigh(H)
    top = ev[-1]
    if not top > 0:
        return ev, np.zeros((6, 0)), 0.0
    keep = ev >= ratio * top
    return ev, V[:, keep], float(max(ev[0], 0.0) / top)


def remap(pred: np.ndarray, dense: np.ndarray, constrained: np.ndarray, s: float) -> np.ndarray:
    """The pose that follows ``dense`` along the ``constrained`` eigenvectors (scaled twist space, median depth
    ``s``) and the prediction ``pred`` along the rest (poses are 4×4; the first-order twist of the small
    correction ``pred⁻¹ · dense``)."""
    rvec, t = matrix_to_rodrigues(inverse(pred) @ dense)
    x = np.concatenate([rvec * s, t])
    x = constrained @ (constrained.T @ x)
    return pred @ rodrigues_to_matrix(x[:3] / s, x[3:])
