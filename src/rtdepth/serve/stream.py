"""The WebSocket ``/v1/stream``: encoded frames in, per frame a JSON message and the depth (.npy) out.

Each connection has its own :class:`~rtdepth.engine.temporal.StreamPredictor` (the temporal filter's state)
and handles one frame at a time through the shared bounded pool; a bad frame is answered with an error
message and the stream goes on.
"""

from __future__ import annotations

import json
import time
from typing import Any

from fastapi import WebSocket, WebSocketDisconnect

from ..engine.temporal import StreamPredictor, TemporalFilter
from .config import ServeConfig
from .encode import npy_bytes, png16_bytes
from .errors import ServeError, bad_request, too_large
from .extras import Extras
from .models import ModelSet, ServedModel
from .pool import InferencePool
from .predict import check_extras, parse_camera, run_prediction

#: the camera's settings keys (pixels of the frames, or the horizontal field of view in degrees)
CAMERA_KEYS = ("fx", "fy", "cx", "cy", "fov")


def _number(key: str, value: Any) -> float | None:
    """A camera setting as a float (None/empty: not given); 422 naming ``key`` otherwise."""
    if value is None or value == "":
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ServeError(422, f"intrinsics: {key} must be a number, got {value!r}") from None


#: what follows each frame's JSON message (``none``: nothing, only the statistics)
OUTPUTS = {"npy": npy_bytes, "png16": png16_bytes, "none": lambda depth: None}


async def stream_frames(ws: WebSocket, models: ModelSet, config: ServeConfig, pool: InferencePool,
                    extras: Extras) -> None:
    """Frames in (binary: an encoded image; text: JSON settings), per frame JSON + depth out.

    Settings (query string at connect, or a text message later): ``model``, ``temporal`` (off|ema|flow),
    ``alpha``, ``output`` (npy: float32 metres | png16: uint16 millimetres | none), ``assess`` and ``restore``
    (bool), the camera ``fx``, ``fy``, ``cx``, ``cy`` (pixels of the frames) or ``fov`` (degrees; none: the assumed
    60° camera, handed to the model by the predict contract); every settings message restarts the filter (send
    ``{"reset": true}`` at a cut).
    """
    await ws.accept()
    settings: dict[str, Any] = {"model": None, "temporal": "ema", "alpha": 0.3, "output": "npy",
                                "assess": False, "restore": False, "fx": None, "fy": None, "cx": None, "cy": None,
                                "fov": None}

    def configure(update: dict[str, Any]) -> tuple[ServedModel, StreamPredictor]:
        unknown = set(update) - set(settings) - {"reset"}
        if unknown:
            raise bad_request(f"settings: unknown key(s) {sorted(unknown)}; known: {sorted(settings)}")
        new = {**settings, **{k: v for k, v in update.items() if k != "reset"}}
        if new["output"] not in OUTPUTS:
            raise bad_request(f"output: must be one of {', '.join(OUTPUTS)}, got {new['output']!r}")
        try:
            new["alpha"] = float(new["alpha"])
            for key in ("assess", "restore"):
                new[key] = str(new[key]).lower() in ("1", "true", "yes")
            flt = TemporalFilter(str(new["temporal"]), alpha=new["alpha"])
        except (TypeError, ValueError) as err:
            raise bad_request(f"temporal: {err}") from None
        check_extras(extras, new["assess"], new["restore"])
        camera = parse_camera(*(_number(key, new[key]) for key in CAMERA_KEYS))
        served_ = models.get(new["model"])
        settings.update(new)
        return served_, StreamPredictor(served_.model, flt, camera)

    try:
        try:
            served, predictor = configure(dict(ws.query_params))
        except ServeError as err:
            await ws.send_json({"type": "error", "status": err.status, "message": err.message})
            await ws.close(code=1008)
            return
        await ws.send_json({"type": "ready", "settings": settings, "model": served.name,
                            "camera": predictor.camera.describe()})
        frame = 0
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                break
            t_start = time.perf_counter()
            if msg.get("text") is not None:
                try:
                    update = json.loads(msg["text"])
                    if not isinstance(update, dict):
                        raise bad_request("settings: send a JSON object")
                    served, predictor = configure(update)
                    await ws.send_json({"type": "ready", "settings": settings, "model": served.name,
                            "camera": predictor.camera.describe()})
                except json.JSONDecodeError as err:
                    await ws.send_json({"type": "error", "status": 400, "message": f"settings: invalid JSON ({err})"})
                except ServeError as err:
                    await ws.send_json({"type": "error", "status": err.status, "message": err.message})
                continue
            data = msg.get("bytes") or b""
            try:
                if len(data) > config.max_upload_bytes:
                    raise too_large(f"frame {frame}: {len(data)} bytes exceed the limit of "
                                    f"{config.max_upload_bytes} bytes")
                async with pool.admit():
                    output = OUTPUTS[settings["output"]]
                    pred = await pool.run(run_prediction, served, data, f"frame {frame}", config, extras,
                                          settings["assess"], settings["restore"], predictor, None,
                                          lambda p, out=output: out(p.depth))  # encoded in the worker
            except ServeError as err:
                await ws.send_json({"type": "error", "frame": frame, "status": err.status, "message": err.message})
                frame += 1
                continue
            payload = pred.encoded
            await ws.send_json({"type": "depth", "frame": frame, "model": served.name,
                                "latency_ms": (time.perf_counter() - t_start) * 1e3,
                                "inference_ms": pred.inference_ms, "decode_ms": pred.decode_ms,
                                "depth": pred.stats, "temporal": {
                                    "mode": settings["temporal"], **predictor.filter.last},
                                "quality": pred.quality, "route": pred.route, "restored": pred.restored,
                                "bytes": 0 if payload is None else len(payload)})
            if payload is not None:
                await ws.send_bytes(payload)
            frame += 1
    except WebSocketDisconnect:
        return
