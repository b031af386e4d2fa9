"""Primitives and analytic ray intersections for the synthetic renderer.

Every primitive is a *unit shape* in its own local frame, mapped to the world by a rotation ``R`` (local →
world), per-axis half-sizes ``s`` and a centre ``c``:  ``x_world = c + R · diag(s) · x_local``.

==========  ==========================================  =====================================
kind        unit shape (local coordinates)              ``s``
==========  ==========================================  =====================================
box         ``max(|x|, |y|, |z|) <= 1``                  half-extents
sphere      ``x² + y² + z² <= 1``  (an ellipsoid)         radii
cylinder    ``x² + y² <= 1, |z| <= 1`` (capped, axis z)   ``(r, r, half-height)``
==========  ==========================================  =====================================

A ray ``p(t) = o + t·d`` maps to the local ray ``o' = M (o − c)``, ``d' = M d`` with
``M = diag(1/s) · Rᵀ``. The map is affine, so the ray parameter ``t`` is *the same* in both frames: the
renderer uses camera rays ``d = R_cam · K⁻¹ · [u, v, 1]ᵀ`` whose optical-axis component is 1, so the first hit
``t`` is directly the z-depth of the pixel. The world normal of a local normal ``n'`` is ``Mᵀ n'`` (normalised).

The kernels take local rays as ``(3, N)`` arrays (float32 for the bulk visibility pass, float64 for the exact
depth of the winning pixels) and return the first hit ``t > tmin`` or ``inf``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BOX, SPHERE, CYLINDER = 0, 1, 2
KIND_NAMES = ("box", "sphere", "cylinder")

# The 8 corners of the unit cube, the OBB of every unit shape, and its 12 edges (corner index pairs).
CUBE_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
CUBE_EDGES = np.array(
    [(i, j) for i in range(8) for j in range(i + 1, 8) if np.abs(CUBE_CORNERS[i] - CUBE_CORNERS[j]).sum() == 2]
)


def rot_z(yaw: float) -> np.ndarray:
    """Rotation by ``yaw`` radians about the world z (up) axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle: float) -> np.ndarray:
    """Rotation by ``angle`` radians about the x axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation by ``angle`` radians about the y axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass
class Primitive:
    """One analytic shape: ``kind`` (BOX, SPHERE, CYLINDER), centre, half-sizes ``scale``, rotation (local →
    world), material index, instance id, and whether it casts shadows."""

    kind: int
    center: tuple[float, float, float]
    scale: tuple[float, float, float]
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    material: int = 0
    instance: int = 0
    occluder: bool = True


def box(center, half, yaw: float = 0.0, **kw) -> Primitive:
    """An oriented box with half-extents ``half``, rotated by ``yaw`` about z."""
    return Primitive(BOX, tuple(center), tuple(half), rot_z(yaw), **kw)


def sphere(center, radius, yaw: float = 0.0, **kw) -> Primitive:
    """A sphere (``radius`` a float) or an ellipsoid (``radius`` three radii, rotated by ``yaw``)."""
    r = (radius,) * 3 if np.isscalar(radius) else tuple(radius)
    return Primitive(SPHERE, tuple(center), r, rot_z(yaw), **kw)


def cylinder(center, radius: float, half_height: float, rotation: np.ndarray | None = None, **kw) -> Primitive:
    """A capped cylinder; its axis is the world z axis unless ``rotation`` maps local z elsewhere."""
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    return Primitive(CYLINDER, tuple(center), (radius, radius, half_height), R, **kw)


class PrimitiveSet:
    """Primitives packed into arrays (float64) for vectorised culling and intersection."""

    def __init__(self, prims: list[Primitive]):
        n = len(prims)
        self.n = n
        self.kind = np.array([p.kind for p in prims], dtype=np.int8).reshape(n)
        self.center = np.array([p.center for p in prims], dtype=np.float64).reshape(n, 3)
        self.scale = np.array([p.scale for p in prims], dtype=np.float64).reshape(n, 3)
        self.rotation = np.array([p.rotation for p in prims], dtype=np.float64).reshape(n, 3, 3)
        self.material = np.array([p.material for p in prims], dtype=np.int32).reshape(n)
        self.instance = np.array([p.instance for p in prims], dtype=np.int32).reshape(n)
        self.occluder = np.array([p.occluder for p in prims], dtype=bool).reshape(n)
        if n and (self.scale <= 0).any():
            bad = int(np.nonzero((self.scale <= 0).any(axis=1))[0][0])
            raise ValueError(f"primitive {bad} has a non-positive size {self.scale[bad].tolist()}")
        # M = diag(1/s) R^T : world -> local (linear part)
        self.M = self.rotation.transpose(0, 2, 1) / self.scale[:, :, None]
        # world-space corners of each primitive's oriented bounding box: (n, 8, 3)
        self.corners = self.center[:, None, :] + np.einsum(
            "nij,kj->nki", self.rotation * self.scale[:, None, :], CUBE_CORNERS
        )

    def top(self) -> np.ndarray:
        """Highest world z of each primitive's bounding box."""
        return self.corners[:, :, 2].max(axis=1)


# --------------------------------------------------------------------------------------------------------------
# intersection kernels: o, d are (3, N) local rays; return the first t > tmin, inf where there is no hit
# --------------------------------------------------------------------------------------------------------------


def intersect_box(o: np.ndarray, d: np.ndarray, tmin: float) -> np.ndarray:
    """Slab test against the unit cube: ``t_near = max_k min(t1_k, t2_k)``, ``t_far = min_k max(t1_k, t2_k)``
    with ``t1,2_k = (∓1 − o_k) / d_k``; hit when ``t_far >= t_near`` and ``t_far > tmin``."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = 1.0 / d
        t1 = (-1.0 - o) * inv
        t2 = (1.0 - o) * inv
        lo = np.minimum(t1, t2)
        hi = np.maximum(t1, t2)
        tn = np.maximum(np.maximum(lo[0], lo[1]), lo[2])
        tf = np.minimum(np.minimum(hi[0], hi[1]), hi[2])
        t = np.where(tn > tmin, tn, tf)
        hit = (tf >= tn) & (tf > tmin)
    return np.where(hit, t, np.inf).astype(o.dtype, copy=False)


def intersect_sphere(o: np.ndarray, d: np.ndarray, tmin: float) -> np.ndarray:
    """Unit sphere, in the cancellation-free form: closest approach ``t_c = −(o·d)/(d·d)``, squared distance
    ``h² = |o + t_c d|²``, hits at ``t_c ∓ sqrt((1 − h²)/(d·d))``."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        tc = -(o[0] * d[0] + o[1] * d[1] + o[2] * d[2]) / dd
        qx = o[0] + tc * d[0]
        qy = o[1] + tc * d[1]
        qz = o[2] + tc * d[2]
        disc = 1.0 - (qx * qx + qy * qy + qz * qz)
        half = np.sqrt(np.maximum(disc, 0.0) / dd)
        tn = tc - half
        tf = tc + half
        t = np.where(tn > tmin, tn, tf)
        hit = (disc >= 0) & (tf > tmin)
    return np.where(hit, t, np.inf).astype(o.dtype, copy=False)


def intersect_cylinder(o: np.ndarray, d: np.ndarray, tmin: float) -> np.ndarray:
    """Unit capped cylinder: the infinite-cylinder interval (closest-approach form in the xy plane)
    intersected with the slab ``|z| <= 1``."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dd = d[0] * d[0] + d[1] * d[1]
        tc = -(o[0] * d[0] + o[1] * d[1]) / dd
        qx = o[0] + tc * d[0]
        qy = o[1] + tc * d[1]
        disc = 1.0 - (qx * qx + qy * qy)
        half = np.sqrt(np.maximum(disc, 0.0) / dd)
        inv = 1.0 / d[2]
        tz1 = (-1.0 - o[2]) * inv
        tz2 = (1.0 - o[2]) * inv
        tn = np.maximum(tc - half, np.minimum(tz1, tz2))
        tf = np.minimum(tc + half, np.maximum(tz1, tz2))
        t = np.where(tn > tmin, tn, tf)
        hit = (disc >= 0) & (tf >= tn) & (tf > tmin)
    return np.where(hit, t, np.inf).astype(o.dtype, copy=False)


KERNELS = {BOX: intersect_box, SPHERE: intersect_sphere, CYLINDER: intersect_cylinder}


# --------------------------------------------------------------------------------------------------------------
# surfaces: local hit point h (3, N) on the unit shape, half-sizes s (3, N) -> local normal, texture coordinates
# --------------------------------------------------------------------------------------------------------------


def surface_box(h: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Face normal (the axis of largest ``|h_k|``) and face coordinates in metres, measured from the box
    corner: face ±x → (y, z), ±y → (x, z), ±z → (x, y)."""
    ah = np.abs(h)
    axis = np.argmax(ah, axis=0)
    n = np.zeros_like(h)
    cols = np.arange(h.shape[1])
    n[axis, cols] = np.sign(h[axis, cols])
    q = (h + 1.0) * s  # metres from the (−,−,−) corner
    u = np.where(axis == 0, q[1], q[0])
    v = np.where(axis == 2, q[1], q[2])
    return n, u, v


def surface_sphere(h: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normal ``h`` (local gradient of ``|x|²``); coordinates: azimuth × mean horizontal radius, height."""
    u = (np.arctan2(h[1], h[0]) + np.pi) * (0.5 * (s[0] + s[1]))
    v = (np.clip(h[2], -1.0, 1.0) + 1.0) * s[2]
    return h.copy(), u, v


def surface_cylinder(h: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Side (normal ``(x, y, 0)``, coordinates azimuth × r and height) or cap (normal ``±z``, coordinates
    x, y): a point is on a cap when ``|z| > sqrt(x² + y²)`` (one of the two is 1 on the surface)."""
    rxy = np.sqrt(h[0] * h[0] + h[1] * h[1])
    cap = np.abs(h[2]) > rxy
    n = np.where(cap, np.stack([np.zeros_like(h[0]), np.zeros_like(h[0]), np.sign(h[2])]), np.stack([h[0], h[1], 0 * h[2]]))
    u = np.where(cap, (h[0] + 1.0) * s[0], (np.arctan2(h[1], h[0]) + np.pi) * s[0])
    v = np.where(cap, (h[1] + 1.0) * s[1], (h[2] + 1.0) * s[2])
    return n, u, v


SURFACES = {BOX: surface_box, SPHERE: surface_sphere, CYLINDER: surface_cylinder}


def concat_ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``concatenate([arange(s, s + n) for s, n in zip(starts, lengths)])`` without a Python loop."""
    lengths = np.asarray(lengths, dtype=np.int64)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.cumsum(lengths) - lengths
    return np.arange(total, dtype=np.int64) + np.repeat(np.asarray(starts, dtype=np.int64) - offsets, lengths)
