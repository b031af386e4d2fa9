"""Optional panels: the perception layer (quality report, restoration) and the router's chosen expert.

The calls follow those layers' documented signatures: ``rtdepth.perception.assess(rgb uint8 [H,W,3]) ->
QualityReport`` (with ``to_dict``), ``rtdepth.perception.restore(rgb, report=None) -> rgb``, and
``router.decide(image [B,3,H,W] in [0,1]) -> [RouteDecision]`` and ``router.predict_decided(image, decisions,
camera)`` on a model ``load_any`` returned (one decision per request: the one reported is the one run).

``rtdepth.perception`` and ``rtdepth.route`` ship in the same package, so they are imported directly; their
functions are called defensively (a failure becomes a message in the response, never a failed depth request).
An :class:`Extras` may be built with other ``assess``/``restore`` callables (or ``None``: not offered), which
is how a deployment turns a panel off and how tests put stand-ins in. Results are converted to JSON-safe values.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import numpy as np
import torch

from .. import perception
from ..route import Router

#: ``Extras(assess=DEFAULT, ...)``: the perception layer's own function
DEFAULT: Any = object()


def jsonable(value: Any, depth: int = 0) -> Any:
    """A JSON-safe copy: dataclasses/mappings/sequences recursively, NumPy/torch scalars to numbers."""
    if depth > 6:
        return str(value)
    if hasattr(value, "to_dict") and callable(value.to_dict):
        value = value.to_dict()
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if isinstance(value, dict):
        return {str(k): jsonable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v, depth + 1) for v in value[:64]]
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist(), depth + 1) if value.size <= 64 else f"array{list(value.shape)}"
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(float(value)) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)


def _to_rgb(img: Any, like: np.ndarray) -> np.ndarray:
    """A restored image back to uint8 ``[H,W,3]`` RGB (accepts the same kinds of images it was given)."""
    if isinstance(img, tuple):
        img = img[0]
    if isinstance(img, dict):
        img = img.get("image", img.get("rgb"))
    if isinstance(img, torch.Tensor):
        t = img.detach().cpu().float()
        if t.ndim == 4:
            t = t[0]
        img = (t.clamp(0, 1).permute(1, 2, 0).numpy() * 255.0 + 0.5).astype(np.uint8)
    img = np.asarray(img)
    if img.dtype != np.uint8:
        img = (np.clip(img.astype(np.float64), 0, 1) * 255.0 + 0.5).astype(np.uint8)
    if img.shape != like.shape:
        raise ValueError(f"restoration returned an image of shape {img.shape}, expected {like.shape}")
    return img


def is_router(model: Any) -> bool:
    """A :class:`rtdepth.route.Router`, or any model that offers the router's documented calls: ``decide`` and
    ``predict_decided(image, decisions, camera)`` (the depth with the experts those decisions chose)."""
    return isinstance(model, Router) or (callable(getattr(model, "decide", None))
                                         and callable(getattr(model, "predict_decided", None)))


class Extras:
    """What the optional layers offer, and safe calls into them."""

    def __init__(self, assess: Callable[..., Any] | None = DEFAULT, restore: Callable[..., Any] | None = DEFAULT
                 ) -> None:
        self._assess = perception.assess if assess is DEFAULT else assess
        self._restore = perception.restore if restore is DEFAULT else restore
        self.perception_reason = (None if callable(self._assess) or callable(self._restore) else
                                  "quality assessment and restoration are turned off in this service")

    @property
    def can_assess(self) -> bool:
        return callable(self._assess)

    @property
    def can_restore(self) -> bool:
        return callable(self._restore)

    def capabilities(self) -> dict[str, Any]:
        return {"perception": {"assess": self.can_assess, "restore": self.can_restore,
                               "reason": self.perception_reason},
                "route": {"available": True, "reason": None}}

    def assess(self, rgb: np.ndarray) -> tuple[Any, dict[str, Any] | None]:
        """``(report object, its JSON)`` for a frame (``rtdepth.perception.assess(uint8 [H,W,3])``);
        ``(None, None)`` when perception is absent, ``(None, {"error": ...})`` when it failed."""
        if not self.can_assess:
            return None, None
        try:
            report = self._assess(rgb)
        except Exception as err:  # noqa: BLE001 - an optional panel must not fail the depth request
            return None, {"error": f"assess failed: {type(err).__name__}: {err}"}
        data = jsonable(report)
        return report, data if isinstance(data, dict) else {"report": data}

    def restore(self, rgb: np.ndarray, report: Any = None) -> tuple[np.ndarray, str | None]:
        """``(restored or original image, error or None)``; the report, when given, spares a second assessment."""
        if not self.can_restore:
            return rgb, "restoration is turned off in this service"
        try:
            out = self._restore(rgb, report) if report is not None else self._restore(rgb)
            return _to_rgb(out, rgb), None
        except Exception as err:  # noqa: BLE001
            return rgb, f"restore failed: {type(err).__name__}: {err}"

    @staticmethod
    def decide(model: Any, image: torch.Tensor) -> tuple[Any, dict[str, Any] | None]:
        """A router's decision for the frame ``image`` (``[3,H,W]`` in [0, 1]; ``router.decide`` takes it as
        ``[1,3,H,W]``): ``(decision, its JSON)`` — the decision is what the request then runs
        (:meth:`rtdepth.route.Router.predict_decided`), so the expert reported is the expert used.
        ``(None, None)`` for a plain model, ``(None, {"error": ...})`` when deciding failed."""
        if not is_router(model):
            return None, None
        try:
            decision = model.decide(image[None])
        except Exception as err:  # noqa: BLE001
            return None, {"error": f"router.decide failed: {type(err).__name__}: {err}"}
        if isinstance(decision, (list, tuple)) and len(decision) == 1:
            decision = decision[0]
        data = jsonable(decision)
        return decision, data if isinstance(data, dict) else {"expert": data}
