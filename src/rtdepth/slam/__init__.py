"""MAV-SLAM back-end (§5): RGB-D visual odometry from any depth source, trajectory errors, TSDF maps."""

from .errors import ate, ate_direct, rpe, trajectory_errors
from .trajectory import Trajectory, read_tum, write_tum
from .tsdf import TSDFMap
from .run import SlamConfig, SlamRunner, run_slam
from .vo import TrackResult, VisualOdometry, VOConfig

__all__ = ["VisualOdometry", "VOConfig", "TrackResult", "Trajectory", "TSDFMap", "ate", "ate_direct", "rpe",
           "trajectory_errors", "read_tum", "write_tum", "SlamConfig", "SlamRunner", "run_slam"]
