"""TSDF fusion map (Open3D 0.19 ``VoxelBlockGrid``, Curless & Levoy 1996 / KinectFusion).

Each frame updates, for every voxel ``v`` near the observed surface in its frustum, the truncated signed
distance ``d = clip(z(π(v)) − z_v, ±μ)`` (``μ`` = ``sdf_trunc``, 4 voxels by default) and the colour as running
weighted means: ``D ← (W·D + d) / (W + 1)``, ``W ← W + 1``. The map is rendered back at any pose by ray
casting the zero crossing of ``D`` (``render``), and exported as a marching-cubes mesh and a point cloud.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..utils import atomic_path
from .geometry import check_K, check_pose, inverse


class TSDFMap:
    """A coloured TSDF volume for frames of size ``width × height`` with intrinsics ``K``.

    ``voxel_size`` in metres; depth beyond ``depth_trunc`` is not integrated; ``block_count`` is the initial
    hash-map capacity (grown when full)."""

    def __init__(self, K: np.ndarray, width: int, height: int, voxel_size: float = 0.02, depth_trunc: float = 4.0,
                 sdf_trunc: float | None = None, block_resolution: int = 8, block_count: int = 20000) -> None:
        import open3d as o3d
        import open3d.core as o3c

        self.o3d, self.o3c = o3d, o3c
        self.K = check_K(K)
        if width < 1 or height < 1:
            raise ValueError(f"TSDFMap needs a positive frame size, got {width}x{height}")
        if voxel_size <= 0 or depth_trunc <= 0:
            raise ValueError(f"voxel_size and depth_trunc must be positive, got {voxel_size}, {depth_trunc}")
        self.width, self.height = int(width), int(height)
        self.voxel_size = float(voxel_size)
        self.depth_trunc = float(depth_trunc)
        self.sdf_trunc = float(sdf_trunc) if sdf_trunc is not None else 4.0 * self.voxel_size
        self.device = o3c.Device("CPU:0")
        self.grid = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
            attr_channels=((1), (1), (3)), voxel_size=self.voxel_size, block_resolution=block_resolution,
            block_count=block_count, device=self.device)
        self.intrinsic = o3c.Tensor(self.K, o3c.float64)
        self.frames = 0
        self.range_map_down_factor = 4

    def _check(self, rgb: np.ndarray, depth: np.ndarray) -> None:
        if rgb.shape != (self.height, self.width, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 {self.height}x{self.width}x3, got {rgb.dtype} {rgb.shape}")
        if depth.shape != (self.height, self.width):
            raise ValueError(f"depth must be {self.height}x{self.width}, got {depth.shape}")

    def integrate(self, rgb: np.ndarray, depth: np.ndarray, pose: np.ndarray) -> None:
        """Fuse one frame (uint8 RGB, depth in metres with 0 invalid) seen from camera-to-world ``pose``."""
        o3d, o3c = self.o3d, self.o3c
        self._check(rgb, depth)
        pose = check_pose(pose)
        d = np.where(np.isfinite(depth), depth, 0).astype(np.float32)
        if not ((d > 0) & (d <= self.depth_trunc)).any():  # Open3D aborts when no block is touched
            return
        depth_t = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(d)))
        color_t = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(rgb, dtype=np.float32) / 255.0))
        extrinsic = o3c.Tensor(inverse(pose), o3c.float64)
        blocks = self.grid.compute_unique_block_coordinates(depth_t, self.intrinsic, extrinsic, 1.0,
                                                            self.depth_trunc, self.sdf_trunc / self.voxel_size)
        self.grid.integrate(blocks, depth_t, color_t, self.intrinsic, self.intrinsic, extrinsic, 1.0,
                            self.depth_trunc, self.sdf_trunc / self.voxel_size)
        self.frames += 1

    def render(self, pose: np.ndarray, K: np.ndarray | None = None, size: tuple[int, int] | None = None,
               weight_threshold: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Ray-cast the map from camera-to-world ``pose``: ``(rgb uint8 [H,W,3], depth float32 [H,W])`` (depth
        0 and colour black where no surface is hit). ``K``/``size`` ``(H, W)`` default to the map's."""
        o3c = self.o3c
        pose = check_pose(pose)
        K = self.K if K is None else check_K(K)
        H, W = (self.height, self.width) if size is None else size
        if self.empty:
            return np.zeros((H, W, 3), np.uint8), np.zeros((H, W), np.float32)
        # only the active blocks: key_tensor() is the whole buffer (capacity rows), whose unused rows hold
        # whatever memory was there — garbage block coordinates that can make the ray cast run for minutes
        hashmap = self.grid.hashmap()
        keys = hashmap.key_tensor()[hashmap.active_buf_indices().to(o3c.int64)]
        out = self.grid.ray_cast(block_coords=keys, intrinsic=o3c.Tensor(K, o3c.float64),
                                 extrinsic=o3c.Tensor(inverse(pose), o3c.float64), width=int(W), height=int(H),
                                 render_attributes=["depth", "color"], depth_scale=1.0, depth_min=0.01,
                                 depth_max=self.depth_trunc * 1.5, weight_threshold=weight_threshold,
                                 range_map_down_factor=self.range_map_down_factor)
        depth = out["depth"].numpy().reshape(H, W).astype(np.float32)
        color = out["color"].numpy().reshape(H, W, 3)
        depth[~np.isfinite(depth)] = 0
        rgb = (np.clip(np.nan_to_num(color), 0, 1) * 255 + 0.5).astype(np.uint8)
        rgb[depth <= 0] = 0
        return rgb, depth

    def mesh(self, weight_threshold: float = 1.0) -> Any:
        """The marching-cubes triangle mesh (legacy ``open3d.geometry.TriangleMesh``, vertex colours)."""
        if self.empty:
            return self.o3d.geometry.TriangleMesh()
        return self.grid.extract_triangle_mesh(weight_threshold=weight_threshold).to_legacy()

    def point_cloud(self, weight_threshold: float = 1.0) -> Any:
        """Surface points (legacy ``open3d.geometry.PointCloud`` with colours and normals)."""
        if self.empty:
            return self.o3d.geometry.PointCloud()
        return self.grid.extract_point_cloud(weight_threshold=weight_threshold).to_legacy()

    @property
    def empty(self) -> bool:
        """No frame fused yet (or none with valid depth): nothing to mesh, render or save."""
        return self.frames == 0

    def save(self, directory: str | os.PathLike) -> dict[str, Path]:
        """Write ``mesh.ply`` and ``cloud.ply`` (binary PLY, atomically) into ``directory``; an empty map
        (no frame fused) writes nothing and returns ``{}``, and a geometry without vertices (too few frames
        fused for a surface above the weight threshold) is left out — Open3D refuses to write it."""
        o3d = self.o3d
        directory = Path(directory)
        if self.empty:
            return {}
        directory.mkdir(parents=True, exist_ok=True)
        paths = {"mesh": directory / "mesh.ply", "cloud": directory / "cloud.ply"}
        for key, geometry, write in (("mesh", self.mesh(), o3d.io.write_triangle_mesh),
                                     ("cloud", self.point_cloud(), o3d.io.write_point_cloud)):
            if len(geometry.vertices if key == "mesh" else geometry.points) == 0:
                del paths[key]
                continue
            with atomic_path(paths[key]) as tmp:  # tmp ends in .ply, so Open3D picks the PLY writer
                if not write(str(tmp), geometry):
                    raise OSError(f"{paths[key]}: Open3D could not write the {key}")
        return paths
