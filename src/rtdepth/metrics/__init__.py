"""Depth metrics and evaluation protocols.

- :func:`depth_metrics`: abs_rel, sq_rel, rmse, rmse_log, log10, silog, mae, δ1–δ3 of one image;
- :func:`structure_metrics`: RASE-Net's structure-aware metrics and the iBims-1 depth-boundary errors;
- :class:`MetricAccumulator`: streaming evaluation, averaged per image or pooled over the dataset;
- :data:`PROTOCOLS`: ``none``, ``kitti_eigen``, ``kitti_kb``, ``nyu`` (crop + depth range).

Reported numbers should always name their protocol (``MetricAccumulator.protocol.name``).
"""

from .accumulator import MetricAccumulator
from .align import ALIGN_METHODS, ALIGN_SPACES, align_prediction
from .depth import DEPTH_KEYS, EmptyImageError, PreparedPair, depth_metrics, prepare_pair
from .edges import canny, distance_to_edges
from .protocols import PROTOCOLS, Protocol, get_protocol
from .structure import STRUCTURE_KEYS, StructureConfig, depth_boundary_errors, depth_edges, structure_metrics

__all__ = [
    "ALIGN_METHODS",
    "ALIGN_SPACES",
    "DEPTH_KEYS",
    "PROTOCOLS",
    "STRUCTURE_KEYS",
    "EmptyImageError",
    "MetricAccumulator",
    "PreparedPair",
    "Protocol",
    "StructureConfig",
    "align_prediction",
    "canny",
    "depth_boundary_errors",
    "depth_edges",
    "depth_metrics",
    "distance_to_edges",
    "get_protocol",
    "prepare_pair",
    "structure_metrics",
]
