"""Coloured point clouds: back-projection of a depth map and a binary little-endian PLY writer/reader.

Back-projection through pinhole intrinsics ``K`` (pixel centres at integer coordinates):

    X = (u − cx)·Z / fx,   Y = (v − cy)·Z / fy,   Z = depth(v, u)

in the camera frame (x right, y down, z forward, metres). The file is standard PLY 1.0 with one ``vertex``
element of ``float x, y, z`` and ``uchar red, green, blue`` — what Open3D, MeshLab and CloudCompare read.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..data.camera import intrinsics_from_fov  # noqa: F401 - re-exported: K from a field of view
from ..utils import atomic_path

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def depth_to_points(depth: np.ndarray, K: np.ndarray, rgb: np.ndarray | None = None,
                    stride: int = 1) -> tuple[np.ndarray, np.ndarray | None]:
    """Points ``[N,3]`` float32 (and colours ``[N,3]`` uint8) of the valid (finite, > 0) pixels of ``depth``."""
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be [H,W], got shape {depth.shape}")
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be 3x3, got shape {K.shape}")
    if rgb is not None and (rgb.shape[:2] != depth.shape or rgb.ndim != 3 or rgb.shape[2] != 3):
        raise ValueError(f"rgb must be [H,W,3] matching depth {depth.shape}, got {rgb.shape}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    v, u = np.mgrid[0:depth.shape[0]:stride, 0:depth.shape[1]:stride]
    z = depth[::stride, ::stride].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    z, u, v = z[ok], u[ok], v[ok]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    pts = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1).astype(np.float32)
    cols = None if rgb is None else np.ascontiguousarray(rgb[::stride, ::stride][ok], dtype=np.uint8)
    return pts, cols


def encode_ply(points: np.ndarray, colors: np.ndarray | None = None) -> bytes:
    """Points ``[N,3]`` (and uint8 colours ``[N,3]``) as the bytes of a binary little-endian PLY file."""
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be [N,3], got shape {points.shape}")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = ["ply", "format binary_little_endian 1.0", "comment written by rtdepth",
              f"element vertex {len(points)}", "property float x", "property float y", "property float z"]
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape != points.shape or colors.dtype != np.uint8:
            raise ValueError(f"colors must be uint8 [N,3] like points {points.shape}, "
                             f"got {colors.dtype} {colors.shape}")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header.append("end_header")
    data = np.empty(len(points), dtype=np.dtype(fields))
    data["x"], data["y"], data["z"] = points[:, 0], points[:, 1], points[:, 2]
    if colors is not None:
        data["red"], data["green"], data["blue"] = colors[:, 0], colors[:, 1], colors[:, 2]
    return ("\n".join(header) + "\n").encode("ascii") + data.tobytes()


def write_ply(path: str | os.PathLike, points: np.ndarray, colors: np.ndarray | None = None) -> None:
    """Write points ``[N,3]`` (and uint8 colours ``[N,3]``) as binary little-endian PLY, atomically."""
    body = encode_ply(points, colors)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(body)


def read_ply(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray | None]:
    """Read the ``vertex`` element of a PLY file (binary little/big endian or ASCII): ``(xyz, rgb or None)``."""
    path = Path(path)
    raw = path.read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise ValueError(f"{path}: not a PLY file (no 'ply' magic or 'end_header')")
    body_start = raw.index(b"\n", end) + 1
    lines = raw[:end].decode("ascii").splitlines()
    fmt, elements = None, []  # [(name, count, [(prop, dtype)])]
    for line in lines[1:]:
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "element":
            elements.append((parts[1], int(parts[2]), []))
        elif parts[0] == "property":
            if parts[1] == "list":
                raise ValueError(f"{path}: list properties (faces) are not supported by read_ply")
            if parts[1] not in _PLY_TYPES:
                raise ValueError(f"{path}: unknown PLY property type {parts[1]!r}")
            elements[-1][2].append((parts[2], _PLY_TYPES[parts[1]]))
    if fmt not in ("binary_little_endian", "binary_big_endian", "ascii"):
        raise ValueError(f"{path}: unsupported PLY format {fmt!r}")
    if not elements or elements[0][0] != "vertex":
        raise ValueError(f"{path}: the first PLY element must be 'vertex'")
    _, count, props = elements[0]
    if fmt == "ascii":
        text = raw[body_start:].decode("ascii").split()
        values = np.array(text[: count * len(props)], dtype=np.float64).reshape(count, len(props))
        cols = {name: values[:, i] for i, (name, _) in enumerate(props)}
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(name, order + t) for name, t in props])
        if len(raw) - body_start < count * dtype.itemsize:
            raise ValueError(f"{path}: truncated PLY body ({len(raw) - body_start} bytes for {count} vertices)")
        arr = np.frombuffer(raw, dtype=dtype, count=count, offset=body_start)
        cols = {name: arr[name] for name, _ in props}
    xyz = np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float32)
    rgb = None
    if all(k in cols for k in ("red", "green", "blue")):
        rgb = np.stack([cols["red"], cols["green"], cols["blue"]], axis=1).astype(np.uint8)
    return xyz, rgb
