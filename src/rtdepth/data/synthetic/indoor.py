"""Indoor rooms: a furnished box room (floor, ceiling, four walls; tables with chairs, shelves, boxes, balls,
cylinders) and a closed camera loop through its free space, at least ``CAMERA_CLEARANCE`` from every wall and
object footprint (the loop is drawn first, furniture is placed around and inside it)."""

from __future__ import annotations

import numpy as np

from .camera import LoopPath
from .geometry import PrimitiveSet, box, cylinder, rot_z, sphere
from .scenes import (
    BRIGHT,
    CAMERA_CLEARANCE,
    DEPTH_RANGE,
    FX_OVER_WIDTH,
    PointLight,
    Room,
    Scene,
    SceneBuilder,
    jitter,
    local,
    pick,
)
from .textures import BRICK, CHECKER, NOISE, SOLID, STRIPES, TILES, WOOD, Material, MaterialTable


# ------------------------------------------------------------------------------------------------ footprints
def _obb_corners(c, h, yaw) -> np.ndarray:
    R = rot_z(yaw)[:2, :2]
    sx, sy = h
    return np.asarray(c)[None] + np.array([[sx, sy], [-sx, sy], [-sx, -sy], [sx, -sy]]) @ R.T


def _obb_overlap(a, b, gap: float = 0.0) -> bool:
    """Separating-axis test of two footprints ``(cx, cy, hx, hy, yaw)``, ``a`` grown by ``gap``."""
    ca = _obb_corners(a[:2], (a[2] + gap, a[3] + gap), a[4])
    cb = _obb_corners(b[:2], b[2:4], b[4])
    for yaw in (a[4], b[4]):
        for axis in (np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])):
            pa, pb = ca @ axis, cb @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _dist_to_obb(points: np.ndarray, fp) -> float:
    """Smallest distance from ``points`` (n, 2) to the footprint rectangle ``fp``."""
    R = rot_z(fp[4])[:2, :2]
    local = np.abs((points - np.asarray(fp[:2])[None]) @ R)
    out = np.maximum(local - np.asarray(fp[2:4])[None], 0.0)
    return float(np.sqrt((out**2).sum(axis=1)).min())


def _inside_room(fp, L, margin: float = 0.02) -> bool:
    c = _obb_corners(fp[:2], fp[2:4], fp[4])
    return bool((c >= margin).all() and (c[:, 0] <= L[0] - margin).all() and (c[:, 1] <= L[1] - margin).all())


class _Floorplan:
    """Footprints placed so far; a new one must lie in the room, apart from the others and from the path."""

    def __init__(self, L, path_xy: np.ndarray, clearance: float):
        self.L, self.path_xy, self.clearance = L, path_xy, clearance
        self.fps: list[tuple] = []

    def ok(self, fp, ignore: tuple = ()) -> bool:
        if not _inside_room(fp, self.L):
            return False
        if _dist_to_obb(self.path_xy, fp) < self.clearance:
            return False
        return not any(_obb_overlap(fp, o, 0.05) for k, o in enumerate(self.fps) if k not in ignore)

    def place(self, rng, hx, hy, wall: bool, tries: int = 60):
        """A free footprint ``(cx, cy, hx, hy, yaw)`` of half-size (hx, hy): against a wall (its back on the wall,
        local +y facing into the room) or anywhere; ``None`` when ``tries`` random draws found none."""
        Lx, Ly = self.L
        for _ in range(tries):
            if wall:
                k = int(rng.integers(4))  # walls x = 0, x = Lx, y = 0, y = Ly
                n = [(1, 0), (-1, 0), (0, 1), (0, -1)][k]  # their inward normals
                yaw = float(np.arctan2(-n[0], n[1]))  # rotates local +y onto n
                length = Ly if k < 2 else Lx
                if length <= 2 * hx + 0.1:
                    continue
                along = rng.uniform(hx + 0.05, length - hx - 0.05)
                off = hy + 0.02
                cx, cy = [(off, along), (Lx - off, along), (along, off), (along, Ly - off)][k]
            else:
                yaw = float(rng.uniform(-np.pi, np.pi)) if rng.random() < 0.6 else float(rng.integers(4)) * np.pi / 2
                cx, cy = rng.uniform(0.3, Lx - 0.3), rng.uniform(0.3, Ly - 0.3)
            fp = (float(cx), float(cy), hx, hy, yaw)
            if self.ok(fp):
                return fp
        return None


# ------------------------------------------------------------------------------------------------ indoor
_WOODS = [(0.55, 0.36, 0.2), (0.42, 0.27, 0.15), (0.68, 0.5, 0.32), (0.35, 0.22, 0.13)]
_PAINTS = [(0.85, 0.82, 0.75), (0.75, 0.8, 0.85), (0.82, 0.75, 0.65), (0.7, 0.78, 0.7), (0.9, 0.88, 0.86)]


def _wood(rng, b: SceneBuilder) -> int:
    c = np.array(pick(rng, _WOODS))
    return b.material(Material(WOOD, jitter(rng, c), jitter(rng, c * 0.6), scale=rng.uniform(0.4, 0.9),
                               aux=rng.uniform(0.08, 0.2), grain=0.08))


def _add_table(rng, b: SceneBuilder, fp, top_h: float) -> int:
    cx, cy, hx, hy, yaw = fp
    iid = b.instance("table")
    wood = _wood(rng, b)
    th = 0.02
    b.add(box((cx, cy, top_h - th), (hx, hy, th), yaw, material=wood, instance=iid))
    leg_mat = wood if rng.random() < 0.6 else b.material(Material(SOLID, jitter(rng, (0.15, 0.15, 0.16)), grain=0.05))
    lh = (top_h - 2 * th) / 2
    round_legs = rng.random() < 0.5
    for sx in (-1, 1):
        for sy in (-1, 1):
            c = local((cx, cy, lh), yaw, (sx * (hx - 0.07), sy * (hy - 0.07), 0.0))
            if round_legs:
                b.add(cylinder(c, 0.025, lh, material=leg_mat, instance=iid))
            else:
                b.add(box(c, (0.025, 0.025, lh), yaw, material=leg_mat, instance=iid))
    return iid


def _add_chair(rng, b: SceneBuilder, fp, mat: int) -> None:
    cx, cy, hw, _, yaw = fp
    iid = b.instance("chair")
    seat_h = rng.uniform(0.42, 0.48)
    b.add(box((cx, cy, seat_h), (hw, hw, 0.02), yaw, material=mat, instance=iid))
    lh = (seat_h - 0.02) / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add(box(local((cx, cy, lh), yaw, (sx * (hw - 0.03), sy * (hw - 0.03), 0)), (0.018, 0.018, lh), yaw,
                      material=mat, instance=iid))
    back_h = rng.uniform(0.35, 0.45)
    b.add(box(local((cx, cy, seat_h + 0.02 + back_h / 2), yaw, (0, -hw + 0.015, 0)), (hw, 0.015, back_h / 2), yaw,
              material=mat, instance=iid))


def _add_box_object(rng, b: SceneBuilder, center, half, yaw) -> None:
    iid = b.instance("box")
    c = jitter(rng, pick(rng, [(0.62, 0.47, 0.3), (0.7, 0.55, 0.36), (0.55, 0.42, 0.28)] + BRIGHT[:3]))
    pat = pick(rng, [NOISE, STRIPES, CHECKER])
    m = b.material(Material(pat, c, jitter(rng, np.array(c) * 0.75), scale=rng.uniform(0.08, 0.25), aux=0.2, grain=0.1))
    b.add(box(center, half, yaw, material=m, instance=iid))


def _ball_material(rng, b: SceneBuilder) -> int:
    c0, c1 = pick(rng, BRIGHT), pick(rng, _PAINTS)
    return b.material(Material(pick(rng, [STRIPES, CHECKER, SOLID]), jitter(rng, c0), jitter(rng, c1),
                               scale=rng.uniform(0.06, 0.15), aux=0.5, grain=0.06))


def _add_shelf(rng, b: SceneBuilder, fp, height: float) -> list[tuple[float, float, float]]:
    """A bookcase (sides, top, bottom, boards, back); returns the board tops ``(z, inner hx, hy)``."""
    cx, cy, hx, hy, yaw = fp
    iid = b.instance("shelf")
    m = _wood(rng, b)
    t = 0.012
    hz = height / 2
    for sx in (-1, 1):
        b.add(box(local((cx, cy, hz), yaw, (sx * (hx - t), 0, 0)), (t, hy, hz), yaw, material=m, instance=iid))
    b.add(box(local((cx, cy, hz), yaw, (0, -hy + 0.006, 0)), (hx - 2 * t, 0.006, hz), yaw, material=m, instance=iid))
    n_boards = int(rng.integers(2, 5))
    levels = np.linspace(0.06, height - t, n_boards + 1)
    boards = []
    for z in levels:
        b.add(box((cx, cy, z), (hx - 2 * t, hy - 0.012, t), yaw, material=m, instance=iid))
        boards.append((z + t, hx - 2 * t, hy - 0.012))
    return boards[:-1]


#: the camera's mean pitch (degrees, negative = down) is drawn from DEFAULT_PITCH; with ``floor_views`` the same
#: draw is mapped onto FLOOR_VIEW_PITCH (the oscillation of up to ±6° comes on top of either)
FLOOR_VIEW_PITCH = (-45.0, -25.0)
DEFAULT_PITCH = (-18.0, -4.0)


def _pitch(drawn: float, floor_views: bool) -> float:
    """The drawn default pitch (degrees), mapped linearly onto ``FLOOR_VIEW_PITCH`` for floor views."""
    if not floor_views:
        return drawn
    (a, b), (c, d) = DEFAULT_PITCH, FLOOR_VIEW_PITCH
    return c + (drawn - a) / (b - a) * (d - c)


def make_indoor(rng: np.random.Generator, frames: int, floor_views: bool = False) -> Scene:
    """A furnished room with a camera looping through its free space (``frames`` is not needed: the loop
    repeats).

    ``floor_views=True`` makes the same room (every random draw as without it) with a plain, untextured floor
    and the camera pitched 25–45° down instead of 4–18°: views whose depth structure is in a large plain
    floor, which patterned floors and level cameras do not teach (docs/REAL.md, "Where δ1 is lost")."""
    Lx, Ly, Hz = rng.uniform(4.5, 7.5), rng.uniform(3.5, 6.0), rng.uniform(2.6, 3.1)
    b = SceneBuilder()

    # the room: floor, ceiling, four walls (one may be an accent wall)
    fc = pick(rng, _WOODS)
    floor_m = pick(rng, [
        Material(WOOD, jitter(rng, fc), jitter(rng, np.array(fc) * 0.6), scale=rng.uniform(0.5, 1.0), aux=rng.uniform(0.12, 0.22), grain=0.08),
        Material(TILES, jitter(rng, pick(rng, _PAINTS)), jitter(rng, (0.35, 0.35, 0.35)), scale=rng.uniform(0.3, 0.6), aux=0.03),
        Material(CHECKER, jitter(rng, (0.82, 0.8, 0.76)), jitter(rng, (0.2, 0.2, 0.22)), scale=rng.uniform(0.3, 0.5), grain=0.06),
        Material(NOISE, jitter(rng, pick(rng, BRIGHT)) , jitter(rng, (0.3, 0.3, 0.3)), scale=rng.uniform(1.0, 3.0), grain=0.2),
    ])
    if floor_views:  # the same draws were made above; only the material differs
        grey = float(np.clip(np.mean(floor_m.c0) + 0.25, 0.55, 0.85))
        floor_m = Material(SOLID, (grey, grey * 0.99, grey * 0.97), grain=0.02)
    floor_mat = b.material(floor_m)
    paint = pick(rng, _PAINTS)
    wall_mat = b.material(Material(pick(rng, [SOLID, NOISE]), jitter(rng, paint), jitter(rng, np.array(paint) * 0.85),
                                   scale=2.0, grain=0.08))
    accent = pick(rng, [
        Material(STRIPES, jitter(rng, paint), jitter(rng, pick(rng, BRIGHT)), scale=rng.uniform(0.15, 0.4), aux=0.5),
        Material(BRICK, jitter(rng, (0.62, 0.3, 0.22)), jitter(rng, (0.78, 0.76, 0.72)), scale=0.075, aux=0.22, grain=0.1),
        Material(CHECKER, jitter(rng, paint), jitter(rng, pick(rng, BRIGHT)), scale=rng.uniform(0.2, 0.5), grain=0.05),
    ])
    accent_mat = b.material(accent)
    ceil_mat = b.material(Material(NOISE, jitter(rng, (0.92, 0.92, 0.9)), jitter(rng, (0.85, 0.85, 0.84)), scale=1.5, grain=0.04))
    floor_id, ceil_id = b.instance("floor"), b.instance("ceiling")
    wall_ids = [b.instance("wall") for _ in range(4)]
    accent_k = int(rng.integers(4))
    room = Room(
        lo=np.zeros(3), hi=np.array([Lx, Ly, Hz]),
        face_instance=np.array(wall_ids + [floor_id, ceil_id], dtype=np.int32),
        face_material=np.array([accent_mat if k == accent_k else wall_mat for k in range(4)] + [floor_mat, ceil_mat], dtype=np.int32),
    )

    # the camera loop first, then the furniture around (and inside) it
    a, bb = Lx / 2 * rng.uniform(0.35, 0.6), Ly / 2 * rng.uniform(0.35, 0.6)
    centre = (Lx / 2 + rng.uniform(-0.25, 0.25), Ly / 2 + rng.uniform(-0.25, 0.25))
    speed = rng.uniform(0.03, 0.05)  # metres per frame
    path = LoopPath(
        center=centre, a=a, b=bb, theta0=rng.uniform(0, 2 * np.pi),
        dtheta=float(rng.choice([-1.0, 1.0])) * speed / np.sqrt((a * a + bb * bb) / 2),
        wobble=(rng.uniform(0, 0.1), rng.uniform(0, 0.1)), phases=tuple(rng.uniform(0, 2 * np.pi, 3)),
        height=rng.uniform(1.15, 1.5), dheight=rng.uniform(0.0, 0.08),
        yaw_amp=np.radians(rng.uniform(0, 25)), yaw_period=rng.uniform(80, 200), yaw_phase=rng.uniform(0, 2 * np.pi),
        pitch_mean=np.radians(_pitch(rng.uniform(*DEFAULT_PITCH), floor_views)), pitch_amp=np.radians(rng.uniform(0, 6)),
        pitch_period=rng.uniform(60, 150), roll_amp=np.radians(rng.uniform(0, 2.5)),
        look_in=np.radians(rng.uniform(10, 40)),
    )
    plan = _Floorplan((Lx, Ly), path.sample_xy(720), CAMERA_CLEARANCE)
    max_top = Hz - 0.5

    for _ in range(int(rng.integers(1, 3))):  # tables with chairs
        hx, hy = rng.uniform(0.35, 0.8), rng.uniform(0.3, 0.45)
        fp = plan.place(rng, hx, hy, wall=rng.random() < 0.3)
        if fp is None:
            continue
        top_h = rng.uniform(0.7, 0.78)
        _add_table(rng, b, fp, top_h)
        plan.fps.append(fp)
        table_k = len(plan.fps) - 1
        chair_mat = _wood(rng, b) if rng.random() < 0.5 else b.material(
            Material(SOLID, jitter(rng, pick(rng, BRIGHT)), grain=0.06))
        for side in rng.permutation(4)[: int(rng.integers(0, 5))]:
            hw = rng.uniform(0.2, 0.24)
            gap = rng.uniform(0.05, 0.2)
            off = [(0, hy + gap + hw), (0, -hy - gap - hw), (hx + gap + hw, 0), (-hx - gap - hw, 0)][side]
            c = np.asarray(local((fp[0], fp[1], 0), fp[4], (*off, 0)))
            face = np.arctan2(fp[1] - c[1], fp[0] - c[0])  # chair +y looks at the table
            cfp = (float(c[0]), float(c[1]), hw, hw, float(face - np.pi / 2))
            if plan.ok(cfp, ignore=(table_k,)):
                _add_chair(rng, b, cfp, chair_mat)
                plan.fps.append(cfp)
        if rng.random() < 0.6:  # something on the table
            ox, oy = rng.uniform(-hx + 0.15, hx - 0.15), rng.uniform(-hy + 0.12, hy - 0.12)
            kind = pick(rng, ["sphere", "cylinder", "box"])
            if kind == "sphere":
                r = rng.uniform(0.05, 0.11)
                b.add(sphere(local((fp[0], fp[1], top_h + r), fp[4], (ox, oy, 0)), r, material=_ball_material(rng, b), instance=b.instance("sphere")))
            elif kind == "cylinder":
                r, hh = rng.uniform(0.04, 0.08), rng.uniform(0.05, 0.15)
                b.add(cylinder(local((fp[0], fp[1], top_h + hh), fp[4], (ox, oy, 0)), r, hh, material=_ball_material(rng, b), instance=b.instance("cylinder")))
            else:
                h3 = (rng.uniform(0.05, 0.12), rng.uniform(0.05, 0.1), rng.uniform(0.03, 0.1))
                _add_box_object(rng, b, local((fp[0], fp[1], top_h + h3[2]), fp[4], (ox, oy, 0)), h3, fp[4] + rng.uniform(-0.5, 0.5))

    for _ in range(int(rng.integers(1, 4))):  # shelves against the walls
        hx, hy = rng.uniform(0.4, 0.8), rng.uniform(0.15, 0.2)
        fp = plan.place(rng, hx, hy, wall=True)
        if fp is None:
            continue
        boards = _add_shelf(rng, b, fp, rng.uniform(1.0, min(2.0, max_top)))
        plan.fps.append(fp)
        for z, bhx, bhy in boards:  # boxes on the boards
            if rng.random() < 0.5:
                h3 = (rng.uniform(0.06, min(0.15, bhx / 2)), rng.uniform(0.05, bhy * 0.9), rng.uniform(0.05, 0.12))
                ox = rng.uniform(-bhx + h3[0], bhx - h3[0])
                _add_box_object(rng, b, local((fp[0], fp[1], z + h3[2]), fp[4], (ox, 0, 0)), h3, fp[4])

    for _ in range(int(rng.integers(2, 6))):  # boxes on the floor, sometimes stacked
        h3 = (rng.uniform(0.12, 0.3), rng.uniform(0.12, 0.3), rng.uniform(0.1, 0.3))
        fp = plan.place(rng, h3[0], h3[1], wall=rng.random() < 0.5)
        if fp is None:
            continue
        _add_box_object(rng, b, (fp[0], fp[1], h3[2]), h3, fp[4])
        plan.fps.append(fp)
        if rng.random() < 0.35:
            h4 = (h3[0] * rng.uniform(0.5, 0.9), h3[1] * rng.uniform(0.5, 0.9), rng.uniform(0.08, 0.2))
            _add_box_object(rng, b, (fp[0], fp[1], 2 * h3[2] + h4[2]), h4, fp[4] + rng.uniform(-0.4, 0.4))

    for _ in range(int(rng.integers(1, 4))):  # balls on the floor
        r = rng.uniform(0.1, 0.3)
        fp = plan.place(rng, r, r, wall=False)
        if fp is None:
            continue
        b.add(sphere((fp[0], fp[1], r), r, material=_ball_material(rng, b), instance=b.instance("sphere")))
        plan.fps.append(fp)

    for _ in range(int(rng.integers(1, 4))):  # cylinders: bins, stools, columns
        r, hh = rng.uniform(0.08, 0.25), rng.uniform(0.15, 0.55)
        fp = plan.place(rng, r, r, wall=rng.random() < 0.5)
        if fp is None:
            continue
        b.add(cylinder((fp[0], fp[1], hh), r, hh, material=_ball_material(rng, b), instance=b.instance("cylinder")))
        plan.fps.append(fp)

    light = PointLight(position=np.array([Lx * rng.uniform(0.3, 0.7), Ly * rng.uniform(0.3, 0.7), Hz - 0.1]),
                       intensity=rng.uniform(0.85, 1.05), ambient=rng.uniform(0.25, 0.35), falloff=4.0)
    lo, hi = DEPTH_RANGE["indoor"]
    return Scene("indoor", PrimitiveSet(b.prims), MaterialTable(b.materials), b.classes, room, light, path,
                 FX_OVER_WIDTH["indoor"], lo, hi)


