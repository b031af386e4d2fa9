"""What every rtdepth configuration shares: the pydantic section base, one YAML loader, one error format,
dotted overrides and the plain-dict form. The training run (:mod:`rtdepth.engine.config`) and the RMS search
(:mod:`rtdepth.rms.config`) are built on it, so both read YAML and report mistakes the same way.

A mistake is a :class:`ConfigError` that names the file (or ``source``) and the key::

    typo.yaml: optim.lr: input should be a valid number, unable to parse string as a number

Overrides are ``dotted.key=value`` strings whose value is parsed as YAML, with YAML 1.2 floats (``1e-4`` is a
float, which PyYAML's 1.1 rules would read as a string):

>>> parse_override("optim.lr=1e-4")
(['optim', 'lr'], 0.0001)
>>> apply_overrides({"train": {"epochs": 25}}, ["train.epochs=3", "model.name=fastdepth"])
{'train': {'epochs': 3}, 'model': {'name': 'fastdepth'}}
>>> class Demo(Section):
...     epochs: int = 25
>>> validate(Demo, {"epoch": 3}, "run.yaml")
Traceback (most recent call last):
    ...
rtdepth.config.ConfigError: run.yaml: epoch: extra inputs are not permitted
>>> config_to_dict(Demo(epochs=3))
{'epochs': 3}
"""

from __future__ import annotations

import copy
import os
import re
from pathlib import Path
from typing import Any, Mapping, Sequence, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from .utils import write_bytes_atomic

__all__ = ["ConfigError", "Section", "YamlLoader", "apply_overrides", "config_to_dict", "deep_merge",
           "format_errors", "parse_override", "read_yaml", "resolve_config_path", "save_yaml", "shipped_configs",
           "validate"]

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A configuration file or override is malformed; the message names the file and the key."""


class Section(BaseModel):
    """A configuration section: unknown keys are errors (a typo names itself), assignments are validated, and
    NaN or ±inf in a number field is refused (they pass every ``> 0`` check)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


class YamlLoader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-4`` as a float (YAML 1.2; PyYAML's 1.1 rules need ``1.0e-4``)."""


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*\.?[0-9_]*|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


# --- errors ------------------------------------------------------------------------------------------
def format_errors(err: ValidationError) -> str:
    """``"key.path: message; …"`` for every error of a pydantic validation (messages start lower-case)."""
    lines = []
    for e in err.errors():
        key = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        msg = msg[0].lower() + msg[1:] if msg else msg
        lines.append(f"{key}: {msg}")
    return "; ".join(lines)


def validate(model: type[M], data: Any, source: str = "config") -> M:
    """``model.model_validate(data)``; a mapping is required, and errors name ``source`` and every bad key."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: the top level must be a mapping of sections, got {type(data).__name__}")
    try:
        return model.model_validate(dict(data))
    except ValidationError as err:
        raise ConfigError(f"{source}: {format_errors(err)}") from None


# --- overrides ---------------------------------------------------------------------------------------
def parse_override(text: str) -> tuple[list[str], Any]:
    """``"train.lr=3e-4"`` → ``(["train", "lr"], 0.0003)``; the value is parsed as YAML."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} is not of the form dotted.key=value")
    key, raw = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(p.strip() for p in parts):
        raise ConfigError(f"override {text!r}: empty key component in {key!r}")
    try:
        value = yaml.load(raw, Loader=YamlLoader) if raw.strip() else ""
    except yaml.YAMLError as err:
        raise ConfigError(f"override {text!r}: value is not valid YAML ({err})") from None
    return [p.strip() for p in parts], value


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A copy of ``data`` with each ``dotted.key=value`` override applied (creating sub-mappings)."""
    out = copy.deepcopy(dict(data))
    for text in overrides:
        parts, value = parse_override(text)
        node = out
        for i, p in enumerate(parts[:-1]):
            child = node.get(p)
            if child is None:
                child = node[p] = {}
            elif not isinstance(child, dict):
                where = ".".join(parts[: i + 1])
                raise ConfigError(f"override {text!r}: {where} is a value ({child!r}), not a section")
            node = child
        node[parts[-1]] = value
    return out


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` merged into a copy of ``base``: mappings recursively, every other value replaced."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


# --- files -------------------------------------------------------------------------------------------
#: the configs shipped inside the package (``configs/`` in the repository is a link to this folder)
SHIPPED_CONFIGS = Path(__file__).resolve().parent / "configs"


def shipped_configs() -> list[str]:
    """The names of the shipped configs (``speed_synth`` for ``configs/speed_synth.yaml``), sorted."""
    return sorted(p.stem for p in SHIPPED_CONFIGS.glob("*.yaml")) if SHIPPED_CONFIGS.is_dir() else []


def resolve_config_path(path: str | os.PathLike, what: str = "config file") -> Path:
    """``path`` when it is a file; else a shipped config: a bare name (``speed_synth``, ``speed_synth.yaml``) or
    the repository path ``configs/NAME.yaml`` used from another working directory. A folder, or a name that is
    neither, is a :class:`ConfigError` naming it (and the shipped configs)."""
    p = Path(path)
    if p.is_file():
        return p
    if p.is_dir():
        raise ConfigError(f"{p}: is a folder, not a {what} (give a YAML file)")
    name = p.name if p.suffix in (".yaml", ".yml") else p.name + ".yaml"
    if p.parent in (Path("."), Path("configs")):
        shipped = SHIPPED_CONFIGS / name
        if shipped.is_file():
            return shipped
    raise ConfigError(f"{p}: {what} not found (shipped configs, usable by name from anywhere: "
                      f"{', '.join(shipped_configs()) or 'none'})")


def read_yaml(path: str | os.PathLike, what: str = "config file") -> dict[str, Any]:
    """The mapping in YAML file ``path`` (empty file: ``{}``); a missing file, bad YAML or a top level that is
    not a mapping is a :class:`ConfigError` naming the file (``what`` says what it was meant to be). ``path`` may
    name a shipped config (:func:`resolve_config_path`)."""
    path = resolve_config_path(path, what)
    try:
        data = yaml.load(path.read_text(), Loader=YamlLoader)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({err})") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections, got {type(data).__name__}")
    return data


def config_to_dict(cfg: BaseModel) -> dict[str, Any]:
    """The resolved config as plain JSON values (tuples as lists), ready for YAML, JSON or a hash."""
    return cfg.model_dump(mode="json")


def save_yaml(cfg: BaseModel, path: str | os.PathLike) -> None:
    """Write the resolved config ``cfg`` as YAML, atomically (keys in field order)."""
    text = yaml.safe_dump(config_to_dict(cfg), sort_keys=False, default_flow_style=None)
    write_bytes_atomic(path, text.encode())
