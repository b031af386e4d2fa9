"""The vectorised NumPy ray caster: primary rays, z-buffer, textures, Lambertian shading and shadow rays.

One primary ray per pixel, ``d = R · K⁻¹ · [u, v, 1]ᵀ`` from the camera centre ``o``; the hit parameter ``t``
is the z-depth (the ray's optical-axis component is 1). Per frame:

1. *background*: the room's interior (slab exit of the room box) or the ground plane ``z = 0``, for every pixel.
2. *culling*: each primitive's oriented bounding box is clipped to the near plane and projected; only pixels
   inside its screen rectangle are paired with it, and for boxes wholly in front of the camera only the span,
   per image row, of its projected edges (rows of pixels, built without Python loops).
3. *visibility*: float32 intersection of all (pixel, primitive) pairs of a kind, reduced per pixel with
   ``np.minimum.at`` against the background depth; the winner of each pixel is kept.
4. *exact depth*: the winners are intersected again in float64 (for a box, its entry slab), giving the depth
   written to disk (exact to the uint16 quantisation), camera-facing normals and texture coordinates.
5. *shading*: albedo from procedural textures; ``albedo · (A + I · max(0, n·l) · V)`` with ``V`` from one
   shadow ray per lit pixel, ``A`` the ambient (outdoors a sky term ``ambient · (0.8 + 0.2 n_z)``) and, for a
   point light at distance ``r``, ``I = intensity / (1 + (r / falloff)²)``. Shadow rays are culled in light space: points are binned in a
   2-D grid (orthographic along the sun, or a downward perspective from the point light) and each occluder is
   tested only against points in the cells its projected box covers (per grid row, the span of its edges). Outdoors, aerial fog and a sky
   with clouds.

Depth is never anti-aliased (one ray per pixel); pixels that see the sky, or a surface outside
``[min_depth, max_depth]``, get depth 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import BOX, CUBE_EDGES, CYLINDER, KERNELS, SPHERE, SURFACES, concat_ranges
from .scenes import Ground, PointLight, Room, Scene
from .textures import albedo, noise

NEAR = 1e-3
_GRID = 128  # light-space grid for shadow culling (128² cells)
_SKY_ZENITH = np.array([0.32, 0.52, 0.85], dtype=np.float32)
_SKY_HORIZON = np.array([0.78, 0.84, 0.9], dtype=np.float32)
_FOG_DISTANCE = 160.0  # metres (outdoor aerial perspective)
_SHADOW_RANGE = 2.0  # shadow rays only for surfaces nearer than this × max_depth (farther ones are fogged)


@dataclass
class RenderOutput:
    rgb: np.ndarray  # uint8 (H, W, 3)
    depth: np.ndarray  # float32 (H, W), metres, 0 = invalid
    instances: np.ndarray  # uint16 (H, W), 0 = background


def clip_project(P: np.ndarray, near: float) -> tuple[np.ndarray, ...]:
    """Bounds of the perspective projection ``(X/Z, Y/Z)`` of convex boxes clipped to ``Z >= near``.

    ``P``: (n, 8, 3) box corners in a camera-like frame (Z forward). The clipped box is the convex hull of its
    corners in front of the plane and the points where its 12 edges cross it, so the bounds of those points'
    projections bound the projection of the box. Returns ``xmin, xmax, ymin, ymax, visible`` (n,)."""
    Z = P[..., 2]
    front = Z >= near
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(front, P[..., 0] / Z, np.nan)
        y = np.where(front, P[..., 1] / Z, np.nan)
        a, b = P[:, CUBE_EDGES[:, 0]], P[:, CUBE_EDGES[:, 1]]
        za, zb = a[..., 2], b[..., 2]
        cross = (za >= near) != (zb >= near)
        s = (near - za) / (zb - za)
        ex = np.where(cross, (a[..., 0] + s * (b[..., 0] - a[..., 0])) / near, np.nan)
        ey = np.where(cross, (a[..., 1] + s * (b[..., 1] - a[..., 1])) / near, np.nan)
    xs = np.concatenate([x, ex], axis=1)
    ys = np.concatenate([y, ey], axis=1)
    visible = front.any(axis=1)
    xs[~visible] = 0.0
    ys[~visible] = 0.0
    return np.nanmin(xs, 1), np.nanmax(xs, 1), np.nanmin(ys, 1), np.nanmax(ys, 1), visible


def _row_spans(xa, ya, xb, yb, v):
    """Horizontal extent, within the band ``[v − ½, v + ½]`` of image row ``v``, of the segments
    ``(xa, ya)–(xb, yb)`` (one row of edges per segment); ``(+inf, −inf)`` when no edge enters the band.

    Each edge is clipped to the band by its parameter range ``s ∈ [0, 1]``; the convex image of a box is bounded
    by its projected edges, so the extremes of those clipped pieces bound the box's pixels in that row."""
    lo = (v - 0.5)[:, None]
    hi = (v + 0.5)[:, None]
    dy = yb - ya
    flat = np.abs(dy) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = (lo - ya) / dy
        s1 = (hi - ya) / dy
    smin = np.minimum(s0, s1)
    smax = np.maximum(s0, s1)
    valid = np.where(flat, (ya >= lo) & (ya <= hi), (smax >= 0) & (smin <= 1))
    smin = np.where(flat, 0.0, np.clip(smin, 0.0, 1.0))
    smax = np.where(flat, 1.0, np.clip(smax, 0.0, 1.0))
    xs0 = xa + smin * (xb - xa)
    xs1 = xa + smax * (xb - xa)
    left = np.where(valid, np.minimum(xs0, xs1), np.inf).min(axis=1)
    right = np.where(valid, np.maximum(xs0, xs1), -np.inf).max(axis=1)
    return left, right


def _segments(starts_lo: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ranges ``[lo_k, lo_k + counts_k)``: the owner index of each element, and the element values."""
    owner = np.repeat(np.arange(counts.size), counts)
    return owner, concat_ranges(starts_lo, counts)


class Renderer:
    """Renders frames of one ``Scene`` at a fixed size and intrinsics ``K``."""

    def __init__(self, scene: Scene, K: np.ndarray, size: tuple[int, int]):
        H, W = size
        self.scene, self.K, self.H, self.W = scene, np.asarray(K, dtype=np.float64), H, W
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        self.Kinv = np.array([[1 / fx, 0, -cx / fx], [0, 1 / fy, -cy / fy], [0, 0, 1.0]])
        u = np.tile(np.arange(W, dtype=np.float64), H)
        v = np.repeat(np.arange(H, dtype=np.float64), W)
        self.u, self.v = u, v
        self.dc = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)])  # (3, N) camera rays, z = 1
        self.dnorm = np.sqrt((self.dc**2).sum(axis=0)).astype(np.float32)  # |d|: distance = t · |d|
        P = scene.prims
        self.occ_ids = np.nonzero(P.occluder)[0]
        self.tops = P.top()
        if isinstance(scene.light, PointLight) and self.occ_ids.size and self.tops[self.occ_ids].max() >= scene.light.position[2]:
            raise ValueError("the point light must lie above every occluder (shadow rays are culled from above)")

    # ---------------------------------------------------------------------------------------------- frame
    def render(self, pose: np.ndarray) -> RenderOutput:
        scene, H, W = self.scene, self.H, self.W
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4):
            raise ValueError(f"pose must be 4x4 camera-to-world, got shape {pose.shape}")
        R, o = pose[:3, :3], pose[:3, 3]
        d = R[:, 0:1] * self.dc[0] + R[:, 1:2] * self.dc[1] + R[:, 2:3] * self.dc[2]  # (3, N) world rays

        t, normal, tu, tv, mat, inst = self._background(o, d)
        prim_at = self._visibility(R, o, t)
        self._exact(prim_at, t, normal, tu, tv, mat, inst)

        hit = np.isfinite(t)
        depth = np.where(hit & (t >= scene.min_depth) & (t <= scene.max_depth), t, 0.0).astype(np.float32)
        rgb = self._shade(o, d, t, hit, normal, tu, tv, mat, prim_at)
        inst = np.where(hit, inst, 0)
        return RenderOutput(rgb.reshape(H, W, 3), depth.reshape(H, W), inst.astype(np.uint16).reshape(H, W))

    # ---------------------------------------------------------------------------------------------- background
    def _background(self, o, d):
        """Depth (float64), normal (float32), texture coordinates, material and instance of the background."""
        N = d.shape[1]
        bg = self.scene.background
        if isinstance(bg, Room):
            with np.errstate(divide="ignore", invalid="ignore"):
                tk = []
                for k in range(3):  # exit distance through the slab of axis k
                    tt = (np.where(d[k] > 0, bg.hi[k], bg.lo[k]) - o[k]) / d[k]
                    tk.append(np.where(tt > 0, tt, np.inf))
            tyz = np.minimum(tk[1], tk[2])
            t = np.minimum(tk[0], tyz)
            axis = np.where(tk[0] <= tyz, 0, np.where(tk[1] <= tk[2], 1, 2))
            pos = np.where(axis == 0, d[0] > 0, np.where(axis == 1, d[1] > 0, d[2] > 0))
            face = 2 * axis + pos
            sign = np.where(pos, -1.0, 1.0).astype(np.float32)  # normals point into the room
            normal = np.stack([(axis == k) * sign for k in range(3)]).astype(np.float32)
            x, y, z = o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]
            tu = np.where(axis == 0, y, x).astype(np.float32)
            tv = np.where(axis == 2, y, z).astype(np.float32)
            return t, normal, tu, tv, bg.face_material[face], bg.face_instance[face]
        if isinstance(bg, Ground):
            down = d[2] < 0
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(down, -o[2] / d[2], np.inf)
            normal = np.zeros((3, N), dtype=np.float32)
            normal[2] = 1.0
            tf = np.where(down, t, 0.0)
            tu = (o[0] + tf * d[0]).astype(np.float32)
            tv = (o[1] + tf * d[1]).astype(np.float32)
            return t, normal, tu, tv, np.full(N, bg.material, np.int32), np.full(N, bg.instance, np.int32)
        raise TypeError(f"unknown background {type(bg).__name__}")

    # ---------------------------------------------------------------------------------------------- visibility
    def _visibility(self, R, o, t_bg) -> np.ndarray:
        """Index of the primitive seen at each pixel (−1 = background); float32 pass over culled pairs."""
        P, W, H = self.scene.prims, self.W, self.H
        N = t_bg.size
        prim_at = np.full(N, -1, dtype=np.int64)
        self._best32 = t_bg.astype(np.float32)
        if P.n == 0:
            return prim_at
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        cam = (P.corners - o) @ R  # (n, 8, 3) corners in camera coordinates
        xmin, xmax, ymin, ymax, vis = clip_project(cam, NEAR)
        u0 = np.floor(np.clip(fx * xmin + cx, -1, W)).astype(np.int64)
        u1 = np.ceil(np.clip(fx * xmax + cx, -1, W)).astype(np.int64)
        v0 = np.floor(np.clip(fy * ymin + cy, -1, H)).astype(np.int64)
        v1 = np.ceil(np.clip(fy * ymax + cy, -1, H)).astype(np.int64)
        vis &= (u1 >= 0) & (u0 <= W - 1) & (v1 >= 0) & (v0 <= H - 1)
        u0, u1 = np.clip(u0, 0, W - 1), np.clip(u1, 0, W - 1)
        v0, v1 = np.clip(v0, 0, H - 1), np.clip(v1, 0, H - 1)

        # per primitive: local ray of pixel (u, v) is  o' + t · A [u, v, 1],  A = M R K⁻¹,  o' = M (o − c)
        self._A = P.M @ (R @ self.Kinv)
        oc = o[None] - P.center
        self._oloc = P.M[:, :, 0] * oc[:, 0:1] + P.M[:, :, 1] * oc[:, 1:2] + P.M[:, :, 2] * oc[:, 2:3]

        # boxes fully in front of the camera project to the convex hull of their projected edges: per image row,
        # only the span of those edges within the row is paired (rather than the whole bounding rectangle)
        with np.errstate(divide="ignore", invalid="ignore"):
            front = (cam[..., 2] > NEAR).all(axis=1)
            px = fx * cam[..., 0] / cam[..., 2] + cx
            py = fy * cam[..., 1] / cam[..., 2] + cy
        ex0, ex1 = px[:, CUBE_EDGES[:, 0]], px[:, CUBE_EDGES[:, 1]]
        ey0, ey1 = py[:, CUBE_EDGES[:, 0]], py[:, CUBE_EDGES[:, 1]]

        best = self._best32
        found = []
        for kind in (BOX, SPHERE, CYLINDER):
            ids = np.nonzero(vis & (P.kind == kind))[0]
            if ids.size == 0:
                continue
            seg_k, seg_v = _segments(v0[ids], v1[ids] - v0[ids] + 1)
            seg_p = ids[seg_k]
            seg_u0 = u0[seg_p]
            seg_u1 = u1[seg_p]
            tight = front[seg_p]
            if tight.any():
                sp = seg_p[tight]
                lo, hi = _row_spans(ex0[sp], ey0[sp], ex1[sp], ey1[sp], seg_v[tight].astype(np.float64))
                seg_u0[tight] = np.maximum(seg_u0[tight], np.floor(np.clip(lo, -1.0, W + 1.0)).astype(np.int64))
                seg_u1[tight] = np.minimum(seg_u1[tight], np.ceil(np.clip(hi, -2.0, W)).astype(np.int64))
                keep = seg_u1 >= seg_u0
                seg_p, seg_v, seg_u0, seg_u1 = seg_p[keep], seg_v[keep], seg_u0[keep], seg_u1[keep]
            seg_len = seg_u1 - seg_u0 + 1
            A = self._A[seg_p]
            pack = np.concatenate(
                [A[:, :, 0].T, (A[:, :, 1] * seg_v[:, None] + A[:, :, 2]).T, self._oloc[seg_p].T]
            ).astype(np.float32)
            rep = np.repeat(pack, seg_len, axis=1)  # (9, pairs)
            pix = concat_ranges(seg_v * W + seg_u0, seg_len)
            uu = (pix % W).astype(np.float32)
            tt = KERNELS[kind](rep[6:9], rep[0:3] * uu + rep[3:6], NEAR)
            h = np.nonzero(tt < best[pix])[0]  # prefilter against the depth found so far
            if h.size == 0:
                continue
            pix, tt = pix[h], tt[h]
            prim = np.repeat(seg_p, seg_len)[h]
            np.minimum.at(best, pix, tt)
            found.append((pix, tt, prim))
        for pix, tt, prim in found:
            w = tt == best[pix]
            prim_at[pix[w]] = prim[w]
        return prim_at

    def _exact(self, prim_at, t, normal, tu, tv, mat, inst) -> None:
        """Float64 depth, world normal and texture coordinates of the pixels won by primitives (in place)."""
        P = self.scene.prims
        obj = np.nonzero(prim_at >= 0)[0]
        if obj.size == 0:
            return
        p_all = prim_at[obj]
        kinds = P.kind[p_all]
        for kind in (BOX, SPHERE, CYLINDER):
            sel = np.nonzero(kinds == kind)[0]
            if sel.size == 0:
                continue
            px, pp = obj[sel], p_all[sel]
            A = self._A[pp]
            dl = A[:, :, 0] * self.u[px, None] + A[:, :, 1] * self.v[px, None] + A[:, :, 2]  # (n, 3)
            ol = self._oloc[pp]
            s = P.scale[pp]
            t32 = self._best32[px].astype(np.float64)
            if kind == BOX:
                # entry slab in float64: t_k = (−sign(d_k) − o_k) / d_k, t = max_k t_k; the entry face's outward
                # normal −sign(d_k)·e_k faces the camera by construction (exact even for grazing rays)
                side = np.where(dl > 0, -1.0, 1.0)
                with np.errstate(divide="ignore", invalid="ignore"):
                    tk = np.where(dl != 0, (side - ol) / dl, -np.inf)
                k = np.argmax(tk, axis=1)
                rows = np.arange(px.size)
                tt = tk[rows, k]
                hloc = ol + tt[:, None] * dl
                q = (hloc + 1.0) * s  # face coordinates in metres from the box corner (as geometry.surface_box)
                su = np.where(k == 0, q[:, 1], q[:, 0])
                sv = np.where(k == 2, q[:, 1], q[:, 2])
                nw = P.rotation[pp, :, k] * side[rows, k][:, None]  # n' = ±e_k: the world normal is ±(column k of R)
            else:
                tt = KERNELS[kind](ol.T, dl.T, NEAR)
                tt = np.where(np.isfinite(tt), tt, t32)  # grazing: keep the float32 t
                hloc = ol + tt[:, None] * dl
                nl, su, sv = SURFACES[kind](hloc.T, s.T)
                # n_world · d_world = n'ᵀ M M⁻¹ d' = n' · d': face the camera
                nl = nl * np.where((nl.T * dl).sum(axis=1) > 0, -1.0, 1.0)
                x = nl.T / s  # world normal ∝ Mᵀ n' = R diag(1/s) n'
                Rg = P.rotation[pp]
                nw = Rg[:, :, 0] * x[:, 0:1] + Rg[:, :, 1] * x[:, 1:2] + Rg[:, :, 2] * x[:, 2:3]
                nw /= np.sqrt((nw * nw).sum(axis=1, keepdims=True))
            t[px] = tt
            normal[:, px] = nw.T
            tu[px], tv[px] = su, sv
            mat[px] = P.material[pp]
            inst[px] = P.instance[pp]

    # ---------------------------------------------------------------------------------------------- shading
    def _shade(self, o, d, t, hit, normal, tu, tv, mat, prim_at) -> np.ndarray:
        """Lambertian shading with shadow rays, fog and sky; returns uint8 (N, 3)."""
        scene, light = self.scene, self.scene.light
        N = t.size
        all_hit = bool(hit.all())
        tt = (t if all_hit else np.where(hit, t, 0.0)).astype(np.float32)
        d32 = d.astype(np.float32)
        n = normal  # faces the camera: it is outside every primitive and inside the room / above the ground
        p = tt * d32  # hit points relative to the camera centre
        if isinstance(light, PointLight):
            L = (light.position - o).astype(np.float32)
            lx, ly, lz = L[0] - p[0], L[1] - p[1], L[2] - p[2]
            dist2 = lx * lx + ly * ly + lz * lz
            ndl = (n[0] * lx + n[1] * ly + n[2] * lz) / np.sqrt(dist2)
            irr = np.float32(light.intensity) / (1.0 + dist2 / np.float32(light.falloff**2))
        else:
            Ls = light.direction.astype(np.float32)
            ndl = n[0] * Ls[0] + n[1] * Ls[1] + n[2] * Ls[2]
            irr = np.float32(light.intensity)
        direct = np.maximum(ndl, 0.0) * irr
        lit = np.nonzero((ndl > 0) & hit & (tt < _SHADOW_RANGE * scene.max_depth))[0]
        if lit.size:
            eps = 2e-3 + 1e-3 * tt[lit]
            origin = p[:, lit] + n[:, lit] * eps
            direct[lit[self._occluded(origin, o, prim_at[lit])]] = 0.0
        if isinstance(light, PointLight):  # a room's bounced light reaches ceilings as much as floors
            shade = np.float32(light.ambient) + direct
        else:  # sky light comes from above
            shade = np.float32(light.ambient) * (0.8 + 0.2 * n[2]) + direct
        if all_hit:
            col = albedo(scene.materials, mat, tu, tv) * shade[:, None]
            idx = None
        else:
            idx = np.nonzero(hit)[0]
            col = albedo(scene.materials, mat[idx], tu[idx], tv[idx]) * shade[idx, None]
        if isinstance(scene.background, Ground):
            dist = (tt if idx is None else tt[idx]) * (self.dnorm if idx is None else self.dnorm[idx])
            fog = (1.0 - np.exp(-dist / np.float32(_FOG_DISTANCE)))[:, None]
            col = col + (_SKY_HORIZON - col) * fog
        if idx is None:
            rgb = col
        else:
            rgb = np.empty((N, 3), dtype=np.float32)
            rgb[idx] = col
            sky = np.nonzero(~hit)[0]
            rgb[sky] = _sky(d[:, sky], o) if isinstance(scene.background, Ground) else 0.0
        return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)

    def _occluded(self, pts: np.ndarray, o: np.ndarray, own: np.ndarray) -> np.ndarray:
        """Shadow test of points ``pts`` (3, m), relative to the camera centre ``o``: does an occluder lie on
        the segment towards the point light, or on the ray towards the sun? ``own`` is the primitive each
        point lies on (−1 for the background); a convex primitive never shadows its own lit side, so that pair
        is skipped."""
        P, light = self.scene.prims, self.scene.light
        m = pts.shape[1]
        occluded = np.zeros(m, dtype=bool)
        ids = self.occ_ids
        if ids.size == 0 or m == 0:
            return occluded
        corners = P.corners[ids] - o  # camera-relative
        point = isinstance(light, PointLight)
        if point:
            Lrel = light.position - o
            # downward perspective from the light: X = x − Lx, Y = y − Ly, Z = Lz − z
            zc = Lrel[2] - pts[2]
            cand = np.nonzero((zc > 1e-6) & (pts[2] + o[2] < self.tops[ids].max()))[0]
            a = (pts[0, cand] - Lrel[0]) / zc[cand]
            b = (pts[1, cand] - Lrel[1]) / zc[cand]
            lc = np.stack([corners[..., 0] - Lrel[0], corners[..., 1] - Lrel[1], Lrel[2] - corners[..., 2]], axis=-1)
            ra0, ra1, rb0, rb1, keep = clip_project(lc, 1e-4)
            with np.errstate(divide="ignore", invalid="ignore"):
                hull = (lc[..., 2] > 1e-4).all(axis=1)  # wholly below the light: the image is the corners' hull
                ca, cb = lc[..., 0] / lc[..., 2], lc[..., 1] / lc[..., 2]
            tmax = 1.0
        else:
            # orthographic along the sun; e1 = the projected vertical, so upright shapes map to thin rectangles
            Ld = light.direction
            up = np.array([0.0, 0.0, 1.0]) if abs(Ld[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
            e1 = up - (up @ Ld) * Ld
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(Ld, e1)
            cand = np.arange(m)
            a = e1[0] * pts[0] + e1[1] * pts[1] + e1[2] * pts[2]
            b = e2[0] * pts[0] + e2[1] * pts[1] + e2[2] * pts[2]
            ca, cb = corners @ e1, corners @ e2
            ra0, ra1, rb0, rb1 = ca.min(1), ca.max(1), cb.min(1), cb.max(1)
            keep = np.ones(ids.size, dtype=bool)
            hull = keep
            tmax = np.inf
        if cand.size == 0:
            return occluded
        order, seg_rect, lo, length = _grid_segments(a, b, ra0, ra1, rb0, rb1, keep, (ca, cb, hull))
        if length.size == 0:
            return occluded
        pp = ids[seg_rect]
        by_kind = np.argsort(P.kind[pp], kind="stable")  # pairs of one kind become contiguous
        pp, lo, length = pp[by_kind], lo[by_kind], length[by_kind]
        pair_pt = order[concat_ranges(lo, length)]
        own_c = own[cand]
        keep_pair = np.repeat(pp, length) != own_c[pair_pt]
        if not keep_pair.all():  # drop (point, its own primitive) pairs
            seg_of = np.repeat(np.arange(length.size), length)[keep_pair]
            length = np.bincount(seg_of, minlength=length.size)
            pair_pt = pair_pt[keep_pair]
        M = P.M[pp].reshape(-1, 9)
        cm = P.center[pp] - o
        e = -(P.M[pp] @ cm[:, :, None])[:, :, 0]  # o' = M p + e
        g = (P.M[pp] @ (Lrel if point else light.direction))  # d' = g − M p (point light) or g (sun)
        pack = np.concatenate([M.T, e.T, g.T]).astype(np.float32)
        rep = np.repeat(pack, length, axis=1)  # (15, pairs)
        q = np.asarray(pts if cand.size == m else pts[:, cand], dtype=np.float32)[:, pair_pt]
        w = np.stack([rep[3 * r] * q[0] + rep[3 * r + 1] * q[1] + rep[3 * r + 2] * q[2] for r in range(3)])
        ol = w + rep[9:12]
        dl = rep[12:15] - w if point else rep[12:15]
        ends = np.concatenate([[0], np.cumsum(np.bincount(P.kind[pp], weights=length, minlength=3).astype(np.int64))])
        hit = np.zeros(pair_pt.size, dtype=bool)
        for kind in (BOX, SPHERE, CYLINDER):
            s0, s1 = ends[kind], ends[kind + 1]
            if s1 > s0:
                hit[s0:s1] = KERNELS[kind](ol[:, s0:s1], dl[:, s0:s1], 1e-5) < tmax
        occluded[cand[pair_pt[hit]]] = True
        return occluded


def _sky(d: np.ndarray, o: np.ndarray) -> np.ndarray:
    """Sky colour of rays ``d`` (3, m): a horizon-to-zenith gradient with clouds on a plane 800 m up."""
    dn = d / np.sqrt((d * d).sum(axis=0))
    elev = np.clip(dn[2], 0.0, 1.0).astype(np.float32)
    base = _SKY_HORIZON + (_SKY_ZENITH - _SKY_HORIZON) * np.sqrt(elev)[:, None]
    h = 800.0 / np.maximum(dn[2], 0.03)
    cloud = np.clip(noise((o[0] + h * dn[0]) / 40.0, (o[1] + h * dn[1]) / 40.0) * 2.2 - 1.1, 0.0, 1.0)
    cloud = cloud * np.clip(elev / 0.15, 0.0, 1.0)
    return base + (np.float32(0.96) - base) * (0.85 * cloud)[:, None]


def _grid_segments(a, b, ra0, ra1, rb0, rb1, keep, hulls=None, G: int = _GRID):
    """Candidate (point, rectangle) pairs for points at 2-D positions ``(a, b)`` and rectangles
    ``[ra0, ra1] × [rb0, rb1]`` (those with ``keep``): points are binned in a G×G grid and sorted by cell, so
    the points of one grid row inside a rectangle's column span are one contiguous run of the sorted order.

    ``hulls = (ca, cb, exact)``: the rectangles' shapes as projected box corners (n, 8); where ``exact``, a
    rectangle is the convex hull of its corners, and each grid row is narrowed to the span of its projected
    edges in that row.

    Returns ``order`` (points sorted by cell) and, per run, the rectangle index, the start in ``order`` and the
    length: the pairs are ``order[start:start + length]`` × rectangle."""
    amin, amax, bmin, bmax = a.min(), a.max(), b.min(), b.max()
    sa = G / max(float(amax - amin), 1e-9)
    sb = G / max(float(bmax - bmin), 1e-9)
    ia = np.clip(((a - amin) * sa).astype(np.int64), 0, G - 1)
    ib = np.clip(((b - bmin) * sb).astype(np.int64), 0, G - 1)
    cell = (ia * G + ib).astype(np.int16 if G * G < 32768 else np.int32)
    order = np.argsort(cell, kind="stable")
    starts = np.zeros(G * G + 1, dtype=np.int64)
    np.cumsum(np.bincount(cell, minlength=G * G), out=starts[1:])
    keep = keep & (ra1 >= amin) & (ra0 <= amax) & (rb1 >= bmin) & (rb0 <= bmax)
    ks = np.nonzero(keep)[0]
    empty = np.zeros(0, dtype=np.int64)
    if ks.size == 0:
        return order, empty, empty, empty
    pa0 = np.clip(((ra0[ks] - amin) * sa).astype(np.int64), 0, G - 1)
    pa1 = np.clip(((ra1[ks] - amin) * sa).astype(np.int64), 0, G - 1)
    pb0 = np.clip(((rb0[ks] - bmin) * sb).astype(np.int64), 0, G - 1)
    pb1 = np.clip(((rb1[ks] - bmin) * sb).astype(np.int64), 0, G - 1)
    seg_k, seg_row = _segments(pa0, pa1 - pa0 + 1)
    c0, c1 = pb0[seg_k], pb1[seg_k]
    if hulls is not None:
        ca, cb, exact = hulls
        tight = np.nonzero(exact[ks][seg_k])[0]
        if tight.size:
            sk = ks[seg_k[tight]]
            ga, gb = (ca[sk] - amin) * sa, (cb[sk] - bmin) * sb  # corners in grid units
            e0, e1 = CUBE_EDGES[:, 0], CUBE_EDGES[:, 1]
            left, right = _row_spans(gb[:, e0], ga[:, e0], gb[:, e1], ga[:, e1], seg_row[tight] + 0.5)
            c0[tight] = np.maximum(c0[tight], np.clip(np.floor(left), 0, G - 1).astype(np.int64))
            c1[tight] = np.minimum(c1[tight], np.clip(np.floor(right), -1, G - 1).astype(np.int64))
    lo = starts[seg_row * G + c0]
    length = np.where(c1 >= c0, starts[seg_row * G + c1 + 1] - lo, 0)
    nz = length > 0
    return order, ks[seg_k[nz]], lo[nz], length[nz]
