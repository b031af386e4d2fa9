"""The model registry (timm style): ``@register_model`` entry points, ``create_model``, ``list_models``,
``load_model``.

An entry point is a function ``name(**config) -> DepthModel`` whose keyword arguments are the model's
configuration. Variants are data, not copies of code: :func:`register_variants` takes a builder and a table
of :class:`Variant` rows (the defaults that differ, the arguments a variant fixes, a one-line description) and
registers one entry point per row, whose signature is the builder's keyword arguments with the row's defaults.

>>> from rtdepth.models import count_parameters, create_model, list_models
>>> list_models("speed*")
['speed', 'speed_050', 'speed_96x128', 'speed_spp']
>>> model = create_model("speed_050", max_depth=20.0)  # the variant's defaults, one override
>>> count_parameters(model), model.input_size, model.max_depth
(683177, (192, 256), 20.0)
>>> model.model_config  # what config.json stores: the overrides and the depth output map
{'max_depth': 20.0, 'depth_map': 'log_sigmoid'}
"""

from __future__ import annotations

import difflib
import fnmatch
import inspect
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from .assets import resolve_model_path
from .base import CONFIG_NAME, DEFAULT_DEPTH_MAP, WEIGHTS_NAME, DepthModel, check_depth_map, read_model_config
from .canonical import check_focal
from .tags import TAGS as _TAGS
from .tags import model_tags

_ENTRY_POINTS: dict[str, Callable[..., DepthModel]] = {}


def register_model(fn: Callable[..., DepthModel] | None = None, *, tags: tuple[str, ...] = ("realtime",)):
    """Register ``fn`` under its function name. Tags: ``realtime`` (exportable) or ``expert``."""

    def wrap(f: Callable[..., DepthModel]) -> Callable[..., DepthModel]:
        name = f.__name__
        if name in _ENTRY_POINTS and _ENTRY_POINTS[name] is not f:
            raise ValueError(f"model {name!r} registered twice")
        _ENTRY_POINTS[name] = f
        _TAGS[name] = set(tags)
        return f

    return wrap(fn) if fn is not None else wrap


@dataclass(frozen=True)
class Variant:
    """One registered variant of a builder: ``doc`` (its one-line description), ``defaults`` (the options whose
    default differs from the builder's), ``fixed`` (arguments the variant sets and does not expose) and
    ``depth_map`` (its default logits → depth map when not ``log_sigmoid``, e.g. an imported network that
    regresses metres: ``linear``)."""

    doc: str
    defaults: Mapping[str, Any] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)
    depth_map: str | None = None


def _builder_signature(builder: Callable[..., DepthModel]) -> inspect.Signature:
    """The builder's own arguments: for a class, its ``__init__``'s without ``self`` (the model metaclass
    defines ``__call__``, which would otherwise hide them behind ``*args, **kwargs``)."""
    if isinstance(builder, type):
        params = list(inspect.signature(builder.__init__).parameters.values())[1:]
        return inspect.Signature(params)
    return inspect.signature(builder)


def variant_entry_point(name: str, builder: Callable[..., DepthModel], variant: Variant,
                        module: str | None = None) -> Callable[..., DepthModel]:
    """The entry point ``name(**options)`` of ``variant``: ``builder(**fixed, **defaults, **options)``.

    Its signature lists the builder's keyword arguments minus the fixed ones, with the variant's defaults, so
    that ``create_model`` checks options and ``rtdepth models`` shows them as for a hand-written entry point.
    """
    built = _builder_signature(builder)
    keywords = [p for p in built.parameters.values() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
    unknown = sorted((set(variant.defaults) | set(variant.fixed)) - {p.name for p in keywords})
    if unknown or set(variant.defaults) & set(variant.fixed):
        raise TypeError(f"variant {name!r}: {getattr(builder, '__qualname__', builder)} has no argument(s) "
                        f"{unknown}, or an argument is both a default and fixed")
    params = [p.replace(kind=p.KEYWORD_ONLY, default=variant.defaults.get(p.name, p.default))
              for p in keywords if p.name not in variant.fixed]
    signature = inspect.Signature(params)

    def entry_point(**options: Any) -> DepthModel:
        bound = signature.bind(**options)
        bound.apply_defaults()
        return builder(**variant.fixed, **bound.arguments)

    entry_point.__name__ = entry_point.__qualname__ = name
    entry_point.__doc__ = variant.doc
    entry_point.__signature__ = signature  # type: ignore[attr-defined]
    entry_point.__module__ = module or builder.__module__
    if variant.depth_map is not None:
        entry_point.default_depth_map = check_depth_map(variant.depth_map)  # type: ignore[attr-defined]
    return entry_point


def register_variants(builder: Callable[..., DepthModel], variants: Mapping[str, Variant], *,
                      tags: tuple[str, ...] = ("realtime",), module: str | None = None) -> None:
    """Register one entry point per row of ``variants`` (name → :class:`Variant`), timm's
    ``generate_default_cfgs`` for rtdepth: the table is the configuration, the builder the only code."""
    for name, variant in variants.items():
        register_model(variant_entry_point(name, builder, variant, module), tags=tags)


def list_models(pattern: str = "*", tag: str | None = None) -> list[str]:
    """Registered model names matching the shell ``pattern`` (and ``tag``, if given), sorted."""
    return sorted(n for n in _ENTRY_POINTS if fnmatch.fnmatch(n, pattern) and (tag is None or tag in _TAGS[n]))


def _check_name(name: str) -> str:
    if name not in _ENTRY_POINTS:
        close = difflib.get_close_matches(name, _ENTRY_POINTS, n=3)
        hint = f"; did you mean {close}?" if close else ""
        raise KeyError(f"unknown model {name!r}{hint} (rtdepth models lists them)")
    return name


def check_model_name(name: str) -> str:
    """``name`` when a model of that name is registered, else ``KeyError`` with close matches."""
    return _check_name(name)


def create_model(name: str, **config: Any) -> DepthModel:
    """Build the registered model ``name`` with configuration overrides ``config``.

    Every model whose ``forward`` maps logits (all real-time ones) also takes ``depth_map`` (``log_sigmoid`` by
    default — or the variant's own, :attr:`Variant.depth_map` —, ``sigmoid``, ``linear``; see
    :mod:`rtdepth.models.base`); it is always recorded in the config."""
    fn = _ENTRY_POINTS[_check_name(name)]
    canonical_focal = config.pop("canonical_focal", None)
    if canonical_focal is not None:
        try:
            canonical_focal = check_focal(canonical_focal, "canonical_focal")
        except (TypeError, ValueError) as err:
            raise ValueError(f"model {name!r}: {err}") from None
    depth_map = config.pop("depth_map", None)
    if depth_map is not None:
        try:
            check_depth_map(depth_map)
        except ValueError as err:
            raise ValueError(f"model {name!r}: {err}") from None
    params = inspect.signature(fn).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        unknown = sorted(set(config) - set(params))
        if unknown:
            raise ValueError(f"model {name!r} has no option(s) {unknown}; options: {sorted(params)}")
    model = fn(**config)
    model.model_name = name
    model.model_config = dict(config)
    if model.maps_logits():
        model.set_depth_map(depth_map or getattr(fn, "default_depth_map", DEFAULT_DEPTH_MAP))
        model.model_config["depth_map"] = model.depth_map
    elif depth_map is not None:
        raise ValueError(f"model {name!r} has its own output (not a logit map); it takes no depth_map")
    if canonical_focal is not None:
        if not model.maps_logits():
            raise ValueError(f"model {name!r} has its own output; it takes no canonical_focal")
        model.canonical_focal = canonical_focal
        model.model_config["canonical_focal"] = canonical_focal
    resolve = getattr(model, "resolved_config", None)  # a model may make its config self-contained (experts)
    if callable(resolve):
        model.model_config = dict(resolve(model.model_config))
    return model


def load_model(path: str | os.PathLike, map_location: str = "cpu") -> DepthModel:
    """Load a folder written by ``save_pretrained`` (``config.json`` + ``model.safetensors``) exactly, or a
    shipped model by name (``load_model("speed_real_indoor")``, :mod:`rtdepth.models.assets`)."""
    from safetensors.torch import load_file

    path = resolve_model_path(path)
    cfg = read_model_config(path)
    name = cfg["rtdepth_model"]
    if name not in _ENTRY_POINTS:
        raise ValueError(f"{path / CONFIG_NAME}: model {name!r} is not registered in this rtdepth "
                         f"(known: {list_models()})")
    weights = path / WEIGHTS_NAME
    if not weights.is_file():
        raise FileNotFoundError(f"{weights}: missing weights file")
    model = create_model(name, **cfg.get("config", {}))
    try:
        state = load_file(str(weights), device=map_location)
    except Exception as err:  # safetensors raises its own error types for corrupt files
        raise ValueError(f"{weights}: cannot read safetensors file ({err})") from err
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as err:  # shape mismatches raise even with strict=False
        detail = " ".join(str(err).split("\n")[1:3]).strip()
        raise ValueError(f"{weights}: weights do not fit model {name!r} with config {cfg.get('config')}: "
                         f"{detail}") from err
    if missing or unexpected:
        raise ValueError(f"{weights}: weights do not fit model {name!r} with config {cfg.get('config')}: "
                         f"missing {missing[:5]}{'…' if len(missing) > 5 else ''}, "
                         f"unexpected {unexpected[:5]}{'…' if len(unexpected) > 5 else ''}")
    model.eval()
    return model
