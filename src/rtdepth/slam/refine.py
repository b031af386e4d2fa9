"""Dense refinement of a PnP pose with Open3D's RGB-D odometry (tensor API,
``open3d.t.pipelines.odometry.rgbd_odometry_multi_scale``), coarse to fine over an image pyramid.

- ``hybrid``: photometric + geometric (depth) residuals (Park, Zhou, Koltun, ICCV 2017);
- ``icp``: dense projective point-to-plane ICP on the back-projected depth;
- ``intensity``: photometric only (Steinbrücker, Sturm, Cremers 2011).

The result is ``T_kf←cur`` (a point of the current camera mapped into the keyframe's camera): Open3D's
``source → target`` transform with source = current frame, target = keyframe. The legacy
``open3d.pipelines.odometry.compute_rgbd_odometry`` computes the same hybrid term but was several times
slower at 256×192 (docs/SLAM.md), so it is not used.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

METHODS = ("hybrid", "icp", "intensity")


class Refiner:
    """Open3D refinement at ``config.refine_scale`` of the frame size ``(H, W)``."""

    def __init__(self, K: np.ndarray, size: tuple[int, int], config: Any) -> None:
        import open3d as o3d

        self.o3d = o3d
        self.ot = o3d.t.pipelines.odometry
        self.config = config
        s = float(config.refine_scale)
        H, W = size
        self.size = (max(int(round(H * s)), 8), max(int(round(W * s)), 8))
        sx, sy = self.size[1] / W, self.size[0] / H
        Ks = np.array([[K[0, 0] * sx, 0, (K[0, 2] + 0.5) * sx - 0.5],
                       [0, K[1, 1] * sy, (K[1, 2] + 0.5) * sy - 0.5], [0, 0, 1]])
        self.K = o3d.core.Tensor(Ks, o3d.core.float64)
        self.method = {"hybrid": self.ot.Method.Hybrid, "icp": self.ot.Method.PointToPlane,
                       "intensity": self.ot.Method.Intensity}[config.refine]
        self.criteria = [self.ot.OdometryConvergenceCriteria(int(n)) for n in config.refine_iterations]
        #: Open3D's fitness (fraction of pixels with a correspondence) of the last :meth:`refine`
        self.last_fitness: float | None = None
        self.params = self.ot.OdometryLossParams(config.refine_depth_diff, min(0.05, config.refine_depth_diff), 0.1)

    def rgbd(self, gray: np.ndarray, depth: np.ndarray) -> Any:
        """An Open3D tensor RGBD image (intensity in [0, 1], depth in metres) at the refinement size."""
        if gray.shape != self.size:
            gray = cv2.resize(gray, (self.size[1], self.size[0]), interpolation=cv2.INTER_AREA)
            depth = cv2.resize(depth, (self.size[1], self.size[0]), interpolation=cv2.INTER_NEAREST)
        g = np.repeat((gray.astype(np.float32) / 255.0)[:, :, None], 3, axis=2)  # Open3D converts RGB to gray
        d = np.ascontiguousarray(depth, dtype=np.float32)
        img = self.o3d.t.geometry.Image
        return self.o3d.t.geometry.RGBDImage(img(g), img(d))

    def refine(self, kf: Any, gray: np.ndarray, depth: np.ndarray, T_kf_cur: np.ndarray) -> np.ndarray | None:
        """The refined ``T_kf←cur``, or ``None`` when Open3D fails or finds too little overlap."""
        if kf.rgbd is None:
            if kf.gray is None:
                return None
            kf.rgbd = self.rgbd(kf.gray, kf.depth)
        cur = self.rgbd(gray, depth)
        init = self.o3d.core.Tensor(np.ascontiguousarray(T_kf_cur), self.o3d.core.float64)
        try:
            res = self.ot.rgbd_odometry_multi_scale(cur, kf.rgbd, self.K, init, 1.0, float(self.config.max_depth),
                                                     self.criteria, self.method, self.params)
        except RuntimeError:
            return None
        T = res.transformation.numpy()
        self.last_fitness = float(res.fitness)
        if res.fitness < 0.1 or not np.isfinite(T).all():
            return None
        return T
