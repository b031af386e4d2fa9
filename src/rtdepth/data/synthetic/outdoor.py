"""Outdoor streets: road (the ground plane), sidewalks, building facades, parked and stopped vehicles, street
lamps, traffic signs, trees and pedestrians along a straight street, and a camera driving in its right-hand lane
(which stays free of objects)."""

from __future__ import annotations

import numpy as np

from .camera import DrivePath
from .geometry import CYLINDER, Primitive, PrimitiveSet, box, cylinder, rot_x, rot_y, rot_z, sphere
from .scenes import BRIGHT, DEPTH_RANGE, FX_OVER_WIDTH, Ground, Scene, SceneBuilder, SunLight, jitter, local, pick
from .textures import FACADE, NOISE, ROAD, SOLID, STRIPES, TILES, Material, MaterialTable


# ------------------------------------------------------------------------------------------------ outdoor
_CAR_PAINT = [(0.75, 0.1, 0.1), (0.1, 0.2, 0.55), (0.85, 0.85, 0.85), (0.08, 0.08, 0.09), (0.5, 0.5, 0.52),
              (0.2, 0.45, 0.25), (0.9, 0.75, 0.2), (0.35, 0.2, 0.12)]
_FACADES = [(0.62, 0.32, 0.25), (0.82, 0.76, 0.64), (0.6, 0.6, 0.6), (0.88, 0.87, 0.84), (0.7, 0.55, 0.42), (0.45, 0.48, 0.52)]
_CLOTHES = [(0.1, 0.12, 0.25), (0.25, 0.25, 0.27), (0.55, 0.1, 0.1), (0.82, 0.8, 0.75), (0.2, 0.4, 0.2), (0.5, 0.4, 0.25)]
_SKIN = [(0.85, 0.66, 0.52), (0.62, 0.45, 0.33), (0.4, 0.28, 0.2)]


def _add_vehicle(rng, b: SceneBuilder, x0: float, y: float, yaw: float, truck: bool) -> float:
    """A car (body, cabin, 4 wheels) or a truck (cab, cargo box, 6 wheels) covering ``[x0, x0 + length]`` along
    the street at lateral position ``y`` (``yaw`` ≈ 0 or π); returns its length."""
    paint = b.material(Material(SOLID, jitter(rng, pick(rng, _CAR_PAINT)), grain=0.04))
    glass = b.material(Material(SOLID, jitter(rng, (0.12, 0.15, 0.2)), grain=0.05))
    tyre = b.material(Material(NOISE, (0.06, 0.06, 0.06), (0.15, 0.15, 0.15), scale=0.5, grain=0.1))
    wheel_rot = rot_z(yaw) @ rot_x(np.pi / 2)
    if not truck:
        iid = b.instance("car")
        L, W = rng.uniform(3.9, 4.8), rng.uniform(1.7, 1.9)
        x = x0 + L / 2
        b.add(box((x, y, 0.62), (L / 2, W / 2, 0.32), yaw, material=paint, instance=iid))
        b.add(box(local((x, y, 1.18), yaw, (-0.08 * L, 0, 0)), (0.27 * L, W / 2 - 0.08, 0.24), yaw, material=glass, instance=iid))
        wheels = [(sx * 0.33 * L, sy * (W / 2 - 0.12)) for sx in (-1, 1) for sy in (-1, 1)]
        r = 0.32
    else:
        iid = b.instance("truck")
        L, W = rng.uniform(6.5, 9.0), 2.4
        x = x0 + L / 2
        cab = 2.0
        b.add(box(local((x, y, 1.65), yaw, (L / 2 - cab / 2, 0, 0)), (cab / 2, W / 2 - 0.05, 1.15), yaw, material=paint, instance=iid))
        cargo_m = b.material(Material(STRIPES, jitter(rng, (0.85, 0.85, 0.82)), jitter(rng, pick(rng, _CAR_PAINT)),
                                      scale=rng.uniform(1.0, 3.0), aux=0.15, grain=0.05))
        b.add(box(local((x, y, 2.1), yaw, (-cab / 2 - 0.1, 0, 0)), (L / 2 - cab / 2 - 0.1, W / 2, 1.35), yaw, material=cargo_m, instance=iid))
        wheels = [(sx, sy * (W / 2 - 0.15)) for sx in (L / 2 - 1.0, -L / 2 + 1.2, -L / 2 + 2.3) for sy in (-1, 1)]
        r = 0.5
    for wx, wy in wheels:
        b.add(cylinder(local((x, y, r), yaw, (wx, wy, 0)), r, 0.11, wheel_rot, material=tyre, instance=iid))
    return L


def _add_pedestrian(rng, b: SceneBuilder, x: float, y: float) -> None:
    s = rng.uniform(0.88, 1.1)
    yaw = rng.uniform(-np.pi, np.pi)
    iid = b.instance("pedestrian")
    legs = b.material(Material(SOLID, jitter(rng, pick(rng, _CLOTHES)), grain=0.08))
    shirt_c = jitter(rng, pick(rng, _CLOTHES + BRIGHT))
    shirt = b.material(Material(pick(rng, [SOLID, STRIPES]), shirt_c, jitter(rng, (0.9, 0.9, 0.9)), scale=0.08, aux=0.5, grain=0.08))
    skin = b.material(Material(SOLID, jitter(rng, pick(rng, _SKIN)), grain=0.05))
    R = rot_z(yaw)
    for sy in (-1, 1):
        b.add(cylinder(local((x, y, 0.43 * s), yaw, (0, sy * 0.1 * s, 0)), 0.075 * s, 0.43 * s, R, material=legs, instance=iid))
        b.add(cylinder(local((x, y, 1.16 * s), yaw, (0, sy * 0.26 * s, 0)), 0.045 * s, 0.29 * s, R, material=shirt, instance=iid))
    b.add(Primitive(CYLINDER, (x, y, 1.16 * s), (0.13 * s, 0.21 * s, 0.3 * s), R, material=shirt, instance=iid))  # elliptic
    b.add(sphere((x, y, 1.59 * s), 0.11 * s, material=skin, instance=iid))


def make_outdoor(rng: np.random.Generator, frames: int) -> Scene:
    """A street with buildings, sidewalks, parked and oncoming vehicles, lamps, signs, trees and people; the
    camera drives along its right lane."""
    b = SceneBuilder()
    lane = 3.5
    parking = rng.random() < 0.7
    hw = lane + (2.3 if parking else 0.6)  # half-width of the road surface
    speed = rng.uniform(0.35, 0.6)
    x_lo, x_hi = -40.0, frames * speed + 160.0
    road_mat = b.material(Material(ROAD, jitter(rng, (0.26, 0.26, 0.27)), (0.86, 0.86, 0.82), scale=1.0, aux=lane, grain=0.18))
    road_id = b.instance("road")
    ground = Ground(road_id, road_mat)

    walk_mat = b.material(Material(TILES, jitter(rng, (0.62, 0.6, 0.56)), jitter(rng, (0.4, 0.4, 0.38)),
                                   scale=rng.uniform(0.3, 0.6), aux=0.04, grain=0.1))
    sw = {side: rng.uniform(2.5, 5.0) for side in (-1, 1)}
    # sidewalks, 15 m deep (under the buildings' fronts; alleys between buildings show them), in 10 m pieces:
    # a long box seen in perspective covers a far larger screen area than its image
    piece, deep = 10.0, 15.0
    xs = np.arange(x_lo - 50.0, x_hi + 50.0, piece)
    for side in (-1, 1):
        iid = b.instance("sidewalk")
        for x in xs:  # a 15 cm curb: its shadow is not worth a shadow test per road pixel
            b.add(box((x + piece / 2, side * (hw + deep / 2), 0.075), (piece / 2, deep / 2, 0.075), material=walk_mat,
                      instance=iid, occluder=False))

    for side in (-1, 1):  # buildings
        x = x_lo - 10.0
        while x < x_hi:
            spacing = rng.uniform(2.2, 3.5)  # window spacing; the width is a whole number of windows
            w = spacing * int(rng.integers(3, 9))
            if rng.random() < 0.3:
                x += rng.uniform(2.0, 8.0)
            depth, height = rng.uniform(8.0, 16.0), rng.uniform(6.0, 26.0)
            front = hw + sw[side] + rng.uniform(0.0, 1.5)
            c0 = jitter(rng, pick(rng, _FACADES))
            m = b.material(Material(FACADE, c0, jitter(rng, (0.2, 0.25, 0.32)), scale=spacing,
                                    aux=rng.uniform(2.9, 3.5), grain=0.1))
            b.add(box((x + w / 2, side * (front + depth / 2), height / 2), (w / 2, depth / 2, height / 2), material=m,
                      instance=b.instance("building")))
            x += w

    taken: list[tuple[float, float, float]] = []  # sidewalk items (x, y, radius)

    def free(x, y, r):
        return all((x - a) ** 2 + (y - c) ** 2 > (r + rr) ** 2 for a, c, rr in taken)

    metal = b.material(Material(NOISE, (0.45, 0.46, 0.48), (0.3, 0.31, 0.33), scale=1.0, grain=0.06))
    for side in (-1, 1):  # street lamps
        x = x_lo + rng.uniform(0, 20)
        while x < x_hi:
            y = side * (hw + 0.5)
            H = rng.uniform(5.5, 8.0)
            iid = b.instance("pole")
            b.add(cylinder((x, y, H / 2), 0.09, H / 2, material=metal, instance=iid))
            b.add(box((x, y - side * 0.8, H - 0.1), (0.05, 0.8, 0.05), material=metal, instance=iid))
            b.add(box((x, y - side * 1.5, H - 0.22), (0.25, 0.14, 0.07), material=metal, instance=iid))
            taken.append((x, y, 0.4))
            x += rng.uniform(18.0, 32.0)

    for side in (-1, 1):  # traffic signs
        x = x_lo + rng.uniform(0, 40)
        while x < x_hi:
            y = side * (hw + 0.35)
            if free(x, y, 0.5):
                H, r = rng.uniform(2.2, 2.8), rng.uniform(0.3, 0.4)
                iid = b.instance("traffic_sign")
                b.add(cylinder((x, y, H / 2), 0.035, H / 2, material=metal, instance=iid))
                face = b.material(Material(pick(rng, [SOLID, STRIPES]), jitter(rng, pick(rng, [(0.8, 0.1, 0.1), (0.1, 0.25, 0.7), (0.9, 0.75, 0.1)])),
                                           (0.92, 0.92, 0.92), scale=0.2, aux=0.3, grain=0.04))
                b.add(cylinder((x + 0.06, y, H - r), r, 0.015, rot_y(np.pi / 2), material=face, instance=iid))
                taken.append((x, y, 0.5))
            x += rng.uniform(40.0, 90.0)

    bark = b.material(Material(STRIPES, (0.3, 0.22, 0.15), (0.22, 0.16, 0.1), scale=0.05, aux=0.4, grain=0.15))
    for side in (-1, 1):  # trees
        if sw[side] < 2.2:
            continue
        x = x_lo + rng.uniform(0, 10)
        while x < x_hi:
            y = side * (hw + rng.uniform(1.0, sw[side] - 0.8))
            R = min(rng.uniform(1.2, 2.4), abs(y) - 3.0)
            if R > 0.8 and rng.random() < 0.65 and free(x, y, R * 0.6):
                iid = b.instance("tree")
                th, tr = rng.uniform(2.2, 3.5), rng.uniform(0.12, 0.22)
                b.add(cylinder((x, y, th / 2), tr, th / 2, material=bark, instance=iid))
                g = jitter(rng, (0.2, 0.42, 0.15), 0.2)
                leaves = b.material(Material(NOISE, g, jitter(rng, np.array(g) * 0.45), scale=0.6, grain=0.2))
                rz = R * rng.uniform(0.9, 1.4)
                b.add(sphere((x, y, th + 0.7 * rz), (R, R * rng.uniform(0.85, 1.0), rz), rng.uniform(0, np.pi), material=leaves, instance=iid))
                taken.append((x, y, R * 0.6))
            x += rng.uniform(8.0, 20.0)

    for _ in range(int((x_hi - x_lo) * rng.uniform(0.06, 0.16))):  # pedestrians on the sidewalks
        side = int(rng.choice([-1, 1]))
        x, y = rng.uniform(x_lo, x_hi), side * (hw + rng.uniform(0.5, sw[side] - 0.4))
        if free(x, y, 0.35):
            _add_pedestrian(rng, b, x, y)
            taken.append((x, y, 0.35))

    if parking:  # parked vehicles along both curbs, facing the traffic direction of their side
        for side in (-1, 1):
            x = x_lo + rng.uniform(0, 8)
            while x < x_hi:
                truck = rng.random() < 0.12
                if rng.random() < 0.65:
                    yaw = (0.0 if side < 0 else np.pi) + rng.uniform(-0.04, 0.04)
                    length = _add_vehicle(rng, b, x, side * (lane + 1.15), yaw, truck)
                    x += length + rng.uniform(0.8, 6.0)
                else:
                    x += rng.uniform(4.0, 12.0)
    x = rng.uniform(10.0, 40.0)
    while x < x_hi:  # stopped oncoming traffic in the left lane
        x += _add_vehicle(rng, b, x, lane / 2 + rng.uniform(-0.2, 0.2), np.pi + rng.uniform(-0.03, 0.03), rng.random() < 0.15)
        x += rng.uniform(25.0, 70.0)

    path = DrivePath(
        x0=0.0, speed=speed, y0=-lane / 2 + rng.uniform(-0.2, 0.2), sway=rng.uniform(0.05, 0.3),
        sway_period=rng.uniform(60, 200), phase=rng.uniform(0, 2 * np.pi), height=rng.uniform(1.5, 1.75),
        yaw_amp=np.radians(rng.uniform(0, 2.0)), pitch_mean=np.radians(rng.uniform(-2.5, 0.5)),
        pitch_amp=np.radians(rng.uniform(0, 0.6)), roll_amp=np.radians(rng.uniform(0, 0.6)), period2=rng.uniform(50, 120),
    )
    elev, az = np.radians(rng.uniform(25, 65)), rng.uniform(0, 2 * np.pi)
    sun = SunLight(np.array([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)]),
                   intensity=rng.uniform(0.85, 1.0), ambient=rng.uniform(0.3, 0.4))
    lo, hi = DEPTH_RANGE["outdoor"]
    return Scene("outdoor", PrimitiveSet(b.prims), MaterialTable(b.materials), b.classes, ground, sun, path,
                 FX_OVER_WIDTH["outdoor"], lo, hi)


