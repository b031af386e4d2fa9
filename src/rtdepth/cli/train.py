"""``rtdepth train CONFIG [key=value ...] [--resume]``: train from a YAML config with dotted overrides."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console

from .app import app

_console = Console(stderr=True)


@app.command("train")
def train_command(
    config: Path = typer.Argument(..., help="YAML config (see configs/)."),
    overrides: Optional[List[str]] = typer.Argument(None, help="dotted overrides, e.g. train.epochs=3 data.root=/x"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in OUT from its checkpoint.pt"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="show progress bars"),
) -> None:
    """Train a depth model; writes config.yaml, log.csv, checkpoint.pt, model/ and metrics.json into OUT.

    Multi-GPU / multi-node: torchrun --nproc_per_node N -m rtdepth.cli train CONFIG ...
    """
    from ..config import read_yaml
    from ..engine import ConfigError, load_config
    from ..engine.distributed import cleanup
    from ..engine.trainer import Trainer
    from .console import fail
    from .paths import check_output_folder

    try:
        if not read_yaml(config):
            raise ConfigError(f"{config}: the config is empty; give at least the data and model sections "
                              f"(see the shipped configs, e.g. rtdepth/configs/*.yaml)")
        cfg = load_config(config, overrides or [])
    except ConfigError as err:
        fail(err)
    check_output_folder(Path(cfg.out), "out=")  # before any data is rendered or read
    if cfg.model.init is None or "name" in cfg.model.model_fields_set:
        from ..models.registry import check_model_name

        try:
            check_model_name(cfg.model.name)
        except KeyError as err:
            fail(f"model.name: {err.args[0]}")
    try:
        trainer = Trainer(cfg, resume=resume, progress=progress)
        summary = trainer.train()
    except (FileNotFoundError, FileExistsError, ValueError, KeyError) as err:  # bad config, data or out=
        fail(err.args[0] if isinstance(err, KeyError) and err.args else err)
    finally:
        cleanup()
    if trainer.dist.is_main:
        best = summary["best"]
        if best["epoch"] is not None:
            _console.print(f"best {best['metric']} {best['value']:.4f} at epoch {best['epoch']} "
                           f"[{summary['protocol']}] -> {Path(cfg.out) / 'model'}")
        else:
            _console.print(f"no validation split: saved the last weights -> {Path(cfg.out) / 'model'}")
