"""The expert module: a transformers depth model behind the ``DepthModel`` contract, and ``create_expert``,
the one builder every registered expert variant calls."""

from __future__ import annotations

import json
import os
from typing import Any, Sequence

import torch
from torch import nn

from ..base import DepthModel
from .loading import DEFAULT, build_hf, load_pretrained
from .preprocess import (PREPROCESSOR_NAME, Preprocess, postprocess_depth, preprocess_from_processor_config,
                         preprocess_image)
from .variants import FAMILIES, ExpertVariant, reference_hf_config, variant


class HFDepthExpert(DepthModel):
    """A transformers depth model behind the ``DepthModel`` contract (preprocessing inside ``forward``)."""

    def __init__(self, hf_model: nn.Module, *, family: str, output_kind: str, prep: Preprocess,
                 min_depth: float, max_depth: float, refine: Sequence[str] = (), seu_tau: float = 0.5,
                 seu_beta: float = 0.3, source: str | None = None) -> None:
        if output_kind not in ("metric", "relative_inverse"):
            raise ValueError(f"output_kind must be 'metric' or 'relative_inverse', got {output_kind!r}")
        super().__init__(input_size=(prep.height, prep.width), output_stride=1, min_depth=min_depth,
                         max_depth=max_depth, refine=refine, seu_tau=seu_tau, seu_beta=seu_beta,
                         mean=prep.mean, std=prep.std)
        self.hf = hf_model
        self.family = family
        self.output_kind = output_kind
        self.prep = prep
        self.source = source
        if "simam" in self.refine:
            if not FAMILIES[family].simam:
                raise ValueError(f"refine=['simam'] is not supported for {family}: its metric head reads every "
                                 f"decoder level, there is no single pre-head feature (use refine=['seu'])")
            cfg = hf_model.config
            self.init_pre_head(int(cfg.fusion_hidden_size))
            self._head_index = int(cfg.head_in_index)
            hf_model.head.register_forward_pre_hook(self._simam_hook, with_kwargs=True)

    def _simam_hook(self, module: nn.Module, args: tuple, kwargs: dict) -> tuple[tuple, dict]:
        """Apply NoEffectSimAM to the one feature map the DPT-style head reads (``head_in_index``)."""
        feats = list(args[0] if args else kwargs.pop("hidden_states"))
        feats[self._head_index] = self.pre_head(feats[self._head_index])
        return (feats, *args[1:]), kwargs

    def preprocess(self, image: torch.Tensor) -> torch.Tensor:
        """Raw RGB ``[B,3,H,W]`` in [0, 1] → the network's normalised ``pixel_values`` (as the processor)."""
        self.check_input(image)
        return preprocess_image(image, self.prep)[0]

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        """Preprocessed ``pixel_values`` → the head's raw output ``[B,1,h,w]`` (metres or relative inverse depth)."""
        return self.hf(pixel_values=x).predicted_depth.unsqueeze(1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """Raw RGB ``[B,3,H,W]`` → ``[B,1,H,W]``: metres in [min_depth, max_depth], or relative inverse
        depth ≥ 0."""
        self.check_input(image)
        pixels, pad = preprocess_image(image, self.prep)
        out = postprocess_depth(self.forward_logits(pixels), tuple(image.shape[-2:]), pad)
        if self.output_kind == "metric":
            out = out.clamp(self.min_depth, self.max_depth)
            if self.post is not None:
                out = self.post(out).clamp(self.min_depth, self.max_depth)
        else:
            out = out.clamp_min(0.0)  # bicubic overshoot below the head's ReLU
            if self.post is not None:
                out = -self.post(-out)  # SEU in depth order, see the module docstring
        return out

    @torch.no_grad()
    def predict(self, image: torch.Tensor, resize_input: bool = False) -> torch.Tensor:
        """As :meth:`DepthModel.predict`, but the input is not pre-resized by default: ``forward`` already resizes
        it as the expert's processor does (keeping the aspect ratio where the processor does)."""
        return super().predict(image, resize_input=resize_input)

    def resolved_config(self, config: dict[str, Any]) -> dict[str, Any]:
        """The registry hook: ``create_model``'s kwargs made self-contained — the full transformers config and
        the preprocessing instead of a weights path or hub id — so that ``load_model`` rebuilds offline."""
        cfg = dict(config)
        cfg["weights"] = None
        cfg["hf_config"] = json_safe(self.hf.config.to_dict())
        cfg["preprocess"] = self.prep.to_dict()
        return cfg

    def config_json(self) -> dict[str, Any]:
        d = super().config_json()
        d["hf_source"] = self.source
        return d

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, family={self.family}, output_kind={self.output_kind}, source={self.source}"


def json_safe(obj: Any) -> Any:
    """A JSON round trip (int dict keys become strings, as transformers' own config.json)."""
    return json.loads(json.dumps(obj, default=str))


def create_expert(name: str, *, weights: str | os.PathLike | None = DEFAULT,
                  hf_config: dict[str, Any] | None = None, preprocess: dict[str, Any] | None = None,
                  refine: Sequence[str] = (), seu_tau: float = 0.5, seu_beta: float = 0.3,
                  min_depth: float | None = None, max_depth: float | None = None) -> HFDepthExpert:
    """Build expert ``name`` (every registered expert calls this; see :mod:`rtdepth.models.experts`).

    ``weights``: ``"default"`` (the variant's hub id), a local folder, another hub id, or None (random weights
    from ``hf_config``, or from the published architecture when ``hf_config`` is None too).
    """
    v = variant(name)
    fam = FAMILIES[v.family]
    if hf_config is not None and weights not in (None, DEFAULT):
        raise ValueError(f"{name}: give either weights={weights!r} or hf_config (random weights), not both")
    processor_cfg = None
    if hf_config is not None or weights is None:
        cfg = hf_config if hf_config is not None else reference_hf_config(name)
        hf_model = build_hf(name, cfg, f"{name}: hf_config")
        source = None
    else:
        if not isinstance(weights, (str, os.PathLike)):
            raise TypeError(f"{name}: weights must be a folder, a hub id or None, got {type(weights).__name__}")
        weights = str(weights)
        hf_model, processor_cfg, source = load_pretrained(name, v.hub_id if weights == DEFAULT else weights)
    prep = fam.preprocess
    if processor_cfg is not None:
        prep = preprocess_from_processor_config(processor_cfg, prep, v.family, f"{source}/{PREPROCESSOR_NAME}")
    prep = prep.updated(preprocess, f"{name}: preprocess")
    lo, hi = _depth_range(v, hf_model.config)
    return HFDepthExpert(hf_model, family=v.family, output_kind=v.output_kind, prep=prep,
                         min_depth=lo if min_depth is None else min_depth,
                         max_depth=hi if max_depth is None else max_depth,
                         refine=refine, seu_tau=seu_tau, seu_beta=seu_beta, source=source)


def _depth_range(v: ExpertVariant, cfg: Any) -> tuple[float, float]:
    """Metric experts: the checkpoint's range; relative ones: DepthModel's required placeholders (unused)."""
    if v.output_kind != "metric":
        return 1e-3, 1e3
    if v.family == "depth_anything":
        return 1e-3, float(cfg.max_depth)
    bins = cfg.bin_configurations
    return float(min(b["min_depth"] for b in bins)), float(max(b["max_depth"] for b in bins))
