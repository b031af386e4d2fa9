"""Core data layer: the sample contract, file I/O, dataset readers, synthetic scenes, augmentation."""

from .io import DataError, read_depth_png, read_rgb, write_depth_png, write_rgb
from .sample import make_sample, validate_sample
from .readers import DATASET_KINDS, load_dataset

__all__ = [
    "DATASET_KINDS",
    "DataError",
    "load_dataset",
    "make_sample",
    "read_depth_png",
    "read_rgb",
    "validate_sample",
    "write_depth_png",
    "write_rgb",
]
