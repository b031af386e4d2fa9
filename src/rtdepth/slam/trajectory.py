"""Trajectories and the TUM trajectory format.

A TUM trajectory file has one pose a line, ``timestamp tx ty tz qx qy qz qw`` (camera-to-world translation
in metres and unit quaternion, scalar last), ``#`` comment lines allowed — what the TUM RGB-D benchmark,
evo and ORB-SLAM write.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..utils import atomic_path


@dataclass
class Trajectory:
    """Timestamps ``[N]`` (seconds, increasing) and camera-to-world poses ``[N,4,4]``."""

    timestamps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))

    def __post_init__(self) -> None:
        self.timestamps = np.asarray(self.timestamps, dtype=np.float64).reshape(-1)
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 4, 4)
        if len(self.timestamps) != len(self.poses):
            raise ValueError(f"trajectory has {len(self.timestamps)} timestamps but {len(self.poses)} poses")
        if not (np.isfinite(self.timestamps).all() and np.isfinite(self.poses).all()):
            raise ValueError("trajectory contains NaN or inf")

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def positions(self) -> np.ndarray:
        """Camera centres ``[N,3]``."""
        return self.poses[:, :3, 3]

    def subset(self, index: np.ndarray) -> "Trajectory":
        return Trajectory(self.timestamps[index], self.poses[index])


def as_trajectory(obj: "Trajectory | tuple[np.ndarray, np.ndarray] | str | os.PathLike") -> Trajectory:
    """A :class:`Trajectory` from itself, a ``(timestamps, poses)`` pair or a TUM file path."""
    if isinstance(obj, Trajectory):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return read_tum(obj)
    if isinstance(obj, tuple) and len(obj) == 2:
        return Trajectory(obj[0], obj[1])
    raise TypeError(f"expected a Trajectory, a (timestamps, poses) pair or a TUM file, got {type(obj).__name__}")


def poses_to_tum_rows(timestamps: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """``[N,8]`` rows ``t tx ty tz qx qy qz qw`` (quaternions with ``qw ≥ 0``)."""
    from scipy.spatial.transform import Rotation  # the slam extra

    q = Rotation.from_matrix(poses[:, :3, :3]).as_quat()  # x, y, z, w
    q = np.where(q[:, 3:4] < 0, -q, q)
    return np.concatenate([timestamps[:, None], poses[:, :3, 3], q], axis=1)


def write_tum(path: str | os.PathLike, trajectory: "Trajectory | tuple[np.ndarray, np.ndarray]") -> Path:
    """Write ``trajectory`` as a TUM file (atomically); returns the path."""
    traj = as_trajectory(trajectory)
    rows = poses_to_tum_rows(traj.timestamps, traj.poses)
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write("# timestamp tx ty tz qx qy qz qw\n")
            for r in rows:
                f.write(f"{r[0]:.6f} " + " ".join(f"{v:.9f}" for v in r[1:]) + "\n")
    return path


def read_tum(path: str | os.PathLike) -> Trajectory:
    """Read a TUM trajectory file; a malformed line is a ``ValueError`` naming the file and line."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: trajectory file not found")
    times, rows = [], []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.replace(",", " ").split()
        if len(fields) != 8:
            raise ValueError(f"{path}:{number}: expected 8 fields (t tx ty tz qx qy qz qw), got {len(fields)}")
        try:
            vals = [float(v) for v in fields]
        except ValueError:
            raise ValueError(f"{path}:{number}: non-numeric field in {line!r}") from None
        q = np.array(vals[4:8])
        if not np.isfinite(vals).all() or np.linalg.norm(q) < 1e-12:
            raise ValueError(f"{path}:{number}: non-finite value or zero quaternion")
        times.append(vals[0])
        rows.append(vals[1:])
    data = np.asarray(rows, dtype=np.float64).reshape(-1, 7)
    poses = np.tile(np.eye(4), (len(data), 1, 1))
    if len(data):
        from scipy.spatial.transform import Rotation  # the slam extra

        poses[:, :3, :3] = Rotation.from_quat(data[:, 3:7]).as_matrix()
        poses[:, :3, 3] = data[:, :3]
    return Trajectory(np.asarray(times), poses)
