"""The engine: training (:class:`Trainer`), evaluation (:func:`evaluate`) and prediction (:func:`predict_paths`).

Configs (``config``), training data plumbing (``data``), optimisers and schedules (``optim``), the loop
(``trainer``), DDP helpers (``distributed``), model loading and batched inference (``inference``),
evaluation (``evaluate``), prediction (``predict``; its inputs ``sources``, its resumable index ``ledger``,
the prefetch/writer threads ``pipeline``; outputs ``colormap``, ``ply``).
"""

from .config import ConfigError, RunConfig, apply_overrides, load_config, save_config, validate_config
from .evaluate import evaluate
from .inference import infer_images, load_any, register_folder_loader, register_loader
from .predict import Camera, make_camera, predict_paths
from .trainer import BestTracker, TrainCallback, Trainer, train

__all__ = [
    "BestTracker",
    "Camera",
    "ConfigError",
    "RunConfig",
    "TrainCallback",
    "Trainer",
    "apply_overrides",
    "evaluate",
    "infer_images",
    "load_any",
    "load_config",
    "make_camera",
    "predict_paths",
    "register_folder_loader",
    "register_loader",
    "save_config",
    "train",
    "validate_config",
]
