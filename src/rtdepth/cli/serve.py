"""``rtdepth serve MODEL_OR_ROUTER... [--host 127.0.0.1 --port 8000 --backend auto]``: the depth service and the
web page."""

from __future__ import annotations

from typing import List, Optional

import typer

from ..data.io import DEFAULT_MAX_PIXELS
from .app import app
from .console import fail, info


@app.command("serve")
def serve_command(
    models: List[str] = typer.Argument(..., help="model folders, run folders, ONNX files/artifacts or routers; "
                                                 "NAME=PATH names one (the first is the default)"),
    host: str = typer.Option("127.0.0.1", "--host", help="address to listen on (0.0.0.0: every interface)"),
    port: int = typer.Option(8000, "--port", min=0, max=65535),
    workers: int = typer.Option(1, "--workers", min=1, help="inference threads"),
    queue: int = typer.Option(32, "--queue", min=0, help="requests that may wait for a worker (then 503)"),
    max_upload_mb: float = typer.Option(20.0, "--max-upload-mb", min=0.001, help="largest upload, MiB"),
    max_pixels: int = typer.Option(DEFAULT_MAX_PIXELS, "--max-pixels", min=1, help="largest image, pixels (the "
                                   "one limit of every reader; 8192 per side)"),
    upload_timeout: float = typer.Option(30.0, "--upload-timeout", min=0.1, help="seconds to receive a body (408)"),
    backend: Optional[str] = typer.Option(None, "--backend", help="auto | torch | onnxruntime | openvino: the "
                                          "runtime the models run on (auto: the fastest installed within 1 % of "
                                          "fp32, as in predict; default: each model's own)"),
    precision: Optional[str] = typer.Option(None, "--precision", help="fp32 | bf16 | fp16 | int8 (with a named "
                                                                      "--backend)"),
    threads: Optional[int] = typer.Option(None, "--threads", min=1, help="intra-op threads per model (with "
                                                                         "--backend; default: the runtime's)"),
    allow_origin: List[str] = typer.Option([], "--allow-origin", help="also let pages from this origin "
                                           "(scheme://host[:port]) open the WebSocket; repeatable (default: "
                                           "the service's own origin only)"),
    log_level: str = typer.Option("info", "--log-level", help="uvicorn log level"),
) -> None:
    """Serve REST (/v1/depth, /v1/pointcloud, /v1/models, /healthz), a WebSocket (/v1/stream) and the page (/)."""
    try:
        from ..serve import ModelSet, ServeConfig, create_app, serve_forever
    except ImportError as err:
        fail(f"the service needs the 'serve' extra (pip install 'rtdepth[serve]'): {err}")
    try:
        if threads is not None and backend is None:
            raise ValueError("--threads goes with --backend (auto, torch, onnxruntime or openvino)")
        config = ServeConfig(max_upload_bytes=int(max_upload_mb * 1024 * 1024), max_pixels=max_pixels,
                             workers=workers, queue=queue, upload_timeout=upload_timeout, backend=backend,
                             precision=precision, threads=threads, allow_origins=tuple(allow_origin))
        loaded = ModelSet(models, config.backend, config.precision, config.threads)
        application = create_app(loaded, config)
    except (ValueError, FileNotFoundError) as err:
        fail(err)
    for name in loaded.names():
        runtime = loaded.get(name).runtime
        if runtime:
            info(f"{name}: {runtime}")
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    info(f"serving {', '.join(loaded.names())} on http://{shown}:{port}  (page: /, API docs: /docs; Ctrl-C stops)")
    try:
        serve_forever(application, config, host, port, log_level=log_level)
    except OSError as err:
        fail(err)
    stats = application.state.pool.stats()
    info(f"stopped: {stats['served']} request(s) served, {stats['rejected']} refused as busy")
