"""Depth models: registry, building blocks, SPEED, EMTNet, FastDepth, MonoDepth-style, refinement
plug-ins (RASE-Net) and foundation experts (through ``transformers``)."""

from .base import DepthModel
from .predict import predict_batch, predict_depth, resize_depth, resize_image
from .profile import count_macs, count_parameters
from .registry import create_model, list_models, load_model, model_tags, register_model

# Model modules register their entry points on import (one line per file).
# -- model modules --
from . import speed, fastdepth  # noqa: F401
from . import emtnet, monodepth  # noqa: F401
from . import experts  # noqa: F401
# -- end model modules --

__all__ = [
    "DepthModel",
    "count_macs",
    "count_parameters",
    "create_model",
    "list_models",
    "load_model",
    "model_tags",
    "register_model",
    "predict_batch",
    "predict_depth",
    "resize_depth",
    "resize_image",
]
