"""The router: a depth model that embeds each frame, lets PolicyNet pick one expert and its scale, and runs only
that expert (MAV-SLAM §4.3). ``routed depth = s_a · D_a(image)``, clamped to the router's depth range.

It honours the ``DepthModel`` contract, so every command that takes a model takes a router: ``input_size``
(H, W), ``min_depth``/``max_depth``, ``output_kind = "metric"``, callable on RGB ``[B,3,H,W]`` in [0, 1] →
depth ``[B,1,H,W]`` (output stride 1: each expert's prediction is resized bilinearly to the input's size), and
``predict`` (any size in, the same size out). Frames of a batch that pick the same expert run as one batch.

A router folder::

    router.json           {"rtdepth_router": 1, "experts": [{"name", "ref"}], "embedding": {…}, "policy": {…},
                           "input_size", "min_depth", "max_depth", "use_scale"}
    policy.safetensors    PolicyNet weights and embedding statistics

Experts and the embedding model are stored as references (asset names or paths, see ``experts.py``), not copies.

Two optional keys (not in the paper) make the choice conservative: ``default_expert`` d with a ``margin`` τ ≥ 0 —
the policy's argmax a replaces d only when it is confidently better, ``log π(a|s) − log π(d|s) ≥ τ`` (τ = 0,
or no default: plain argmax) — and ``scale_experts``, the experts whose predicted scale is applied (absent: all;
the others return ``D_a`` as predicted, e.g. canonical-camera experts whose metric scale comes from the focal).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import torch
from torch import nn

from ..data.camera import Camera, make_camera
from ..models import resize_depth
from ..models.predict import predict_batch
from ..utils import atomic_path, write_json_atomic
from .embed import build_embedder
from .experts import Expert, asset_path, list_assets, load_expert
from .policy import PolicyNet, choose_with_default

ROUTER_FILE = "router.json"
POLICY_FILE = "policy.safetensors"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class RouteDecision:
    """The policy's choice for one frame: expert name and index, its scale, and π(·|s) over all experts."""

    expert: str
    index: int
    scale: float
    probs: list[float]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class Router(nn.Module):
    """Experts + embedder + PolicyNet; see the module docstring."""

    output_kind = "metric"
    output_stride = 1

    def __init__(self, experts: Sequence[Expert], embedder: nn.Module, policy: PolicyNet, *,
                 input_size: Sequence[int] | None = None, min_depth: float | None = None,
                 max_depth: float | None = None, use_scale: bool = True, default_expert: str | None = None,
                 margin: float = 0.0, scale_experts: Sequence[str] | None = None) -> None:
        super().__init__()
        if len(experts) < 2:
            raise ValueError(f"Router: needs at least 2 experts, got {len(experts)}")
        names = [e.name for e in experts]
        if len(set(names)) != len(names):
            raise ValueError(f"Router: expert names must be unique, got {names}")
        if policy.num_experts != len(experts):
            raise ValueError(f"Router: the policy has {policy.num_experts} actions for {len(experts)} experts")
        if getattr(embedder, "dim", policy.embed_dim) != policy.embed_dim:
            raise ValueError(f"Router: embedder gives {embedder.dim}-d embeddings, the policy takes {policy.embed_dim}")
        self.expert_list = list(experts)
        self.expert_modules = nn.ModuleList([e.model for e in experts if isinstance(e.model, nn.Module)])
        self.embedder = embedder
        self.policy = policy
        if input_size is None:
            input_size = max((e.input_size for e in experts), key=lambda s: s[0] * s[1])
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.min_depth = float(min_depth if min_depth is not None else min(e.min_depth for e in experts))
        self.max_depth = float(max_depth if max_depth is not None else max(e.max_depth for e in experts))
        if not 0 < self.min_depth < self.max_depth:
            raise ValueError(f"Router: need 0 < min_depth < max_depth, got {self.min_depth}, {self.max_depth}")
        self.use_scale = bool(use_scale)
        if default_expert is not None and default_expert not in names:
            raise ValueError(f"Router: default_expert {default_expert!r} is not one of the experts {names}")
        if not margin >= 0:
            raise ValueError(f"Router: margin must be >= 0, got {margin}")
        self.default_expert = default_expert
        self.margin = float(margin)
        unknown = sorted(set(scale_experts or ()) - set(names))
        if unknown:
            raise ValueError(f"Router: scale_experts {unknown} are not experts ({names})")
        self.scale_experts = None if scale_experts is None else [n for n in names if n in set(scale_experts)]
        self.model_name = "router"

    # --- the public interface --------------------------------------------------------------------
    @property
    def experts(self) -> list[str]:
        """The experts' names, in action order."""
        return [e.name for e in self.expert_list]

    def _check(self, image: torch.Tensor) -> torch.Tensor:
        if not isinstance(image, torch.Tensor):
            raise TypeError(f"router: image must be a torch.Tensor, got {type(image).__name__}")
        if image.ndim == 3:
            image = image[None]
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"router: image must be [B,3,H,W] RGB, got shape {tuple(image.shape)}")
        return image.float()

    def expert_scales(self, scales: torch.Tensor) -> torch.Tensor:
        """The policy's scales ``[B, N]`` with those of experts outside ``scale_experts`` set to 1."""
        if self.scale_experts is None:
            return scales
        keep = torch.tensor([n in self.scale_experts for n in self.experts], device=scales.device)
        return torch.where(keep, scales, torch.ones_like(scales))

    def choose(self, logits: torch.Tensor) -> torch.Tensor:
        """The chosen expert per frame ``[B]`` from the policy's logits ``[B, N]``: the argmax a, unless a default
        d is set and ``log π(a) − log π(d) < margin`` (then d)."""
        d = None if self.default_expert is None else self.experts.index(self.default_expert)
        return choose_with_default(logits, d, self.margin)

    @torch.no_grad()
    def policy_outputs(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(π(·|s) [B, N], scales [B, N])`` for RGB ``[B,3,H,W]`` (scales of experts outside
        ``scale_experts`` are 1)."""
        image = self._check(image)
        logits, scales = self.policy(self.embedder(image))
        return torch.softmax(logits, dim=1), self.expert_scales(scales)

    @torch.no_grad()
    def decide(self, image: torch.Tensor) -> list[RouteDecision]:
        """One :class:`RouteDecision` per frame: the chosen expert (:meth:`choose`) and its scale (1 without
        ``use_scale``)."""
        probs, scales = self.policy_outputs(image)
        idx = self.choose(torch.log(probs.clamp_min(1e-30)))
        return [RouteDecision(self.expert_list[int(a)].name, int(a),
                              float(scales[b, a]) if self.use_scale else 1.0, [float(p) for p in probs[b]])
                for b, a in enumerate(idx)]

    @property
    def uses_focal(self) -> bool:
        """Whether some expert's metric scale depends on the focal length (the predict contract then hands the
        camera's focal length at the router's input to :meth:`forward`)."""
        return any(e.uses_focal for e in self.expert_list)

    @torch.no_grad()
    def run(self, image: torch.Tensor, decisions: Sequence[RouteDecision],
            focal: float | Sequence[float] | torch.Tensor | None = None) -> torch.Tensor:
        """Depth ``[B,1,H,W]`` with each frame's expert and scale taken from ``decisions``; ``focal``: fx in pixels
        of ``image`` (one value or one per frame), passed to canonical-camera experts."""
        image = self._check(image)
        if len(decisions) != image.shape[0]:
            raise ValueError(f"router: {len(decisions)} decisions for a batch of {image.shape[0]}")
        H, W = image.shape[-2:]
        out = image.new_zeros(image.shape[0], 1, H, W)
        index = torch.tensor([d.index for d in decisions], device=image.device)
        scale = torch.tensor([d.scale for d in decisions], dtype=out.dtype, device=image.device).view(-1, 1, 1, 1)
        f = None
        if focal is not None:
            f = torch.as_tensor(focal, dtype=torch.float32, device=image.device).reshape(-1)
            f = f.expand(image.shape[0]) if f.numel() == 1 else f
            if f.numel() != image.shape[0]:
                raise ValueError(f"router: {f.numel()} focal lengths for a batch of {image.shape[0]}")
        for k in index.unique().tolist():
            rows = (index == k).nonzero().flatten()
            depth = resize_depth(self.expert_list[k](image[rows], None if f is None else f[rows]), (H, W))
            out[rows] = depth.to(out.dtype) * scale[rows]
        return out.clamp(self.min_depth, self.max_depth)

    @torch.no_grad()
    def route(self, image: torch.Tensor, focal: float | Sequence[float] | torch.Tensor | None = None
              ) -> tuple[torch.Tensor, list[RouteDecision]]:
        """``(depth [B,1,H,W], decisions)``: one policy pass, then only the chosen experts (``focal`` as in
        :meth:`run`)."""
        decisions = self.decide(image)
        return self.run(image, decisions, focal), decisions

    def forward(self, image: torch.Tensor, focal: float | Sequence[float] | torch.Tensor | None = None
                ) -> torch.Tensor:
        return self.route(image, focal)[0]

    @torch.no_grad()
    def predict(self, image: torch.Tensor, resize_input: bool = True, fx: float | None = None, *,
                camera: Camera | None = None, tta: str | None = None) -> torch.Tensor:
        """The predict contract (:func:`rtdepth.models.predict.predict_depth`): ``[B,3,H,W]`` (or ``[3,H,W]``)
        → ``[B,1,H,W]`` at the input's resolution, the camera's focal length reaching canonical experts."""
        image = self._check(image)
        if fx is not None:
            if camera is not None:
                raise ValueError("router.predict: give camera or fx, not both")
            camera = make_camera(fx=fx)
        return predict_batch(self, image, camera, tta=tta, resize=resize_input)

    @torch.no_grad()
    def predict_decided(self, image: torch.Tensor, decisions: Sequence[RouteDecision],
                        camera: Camera | None = None) -> torch.Tensor:
        """The predict contract with the experts and scales fixed by ``decisions`` (the agents' depth tool):
        ``[B,3,H,W]`` at any size → ``[B,1,H,W]``, the camera's focal length reaching canonical experts."""
        return predict_batch(_Decided(self, list(decisions)), self._check(image), camera)

    def with_scale(self, use_scale: bool) -> "Router":
        """The same router sharing its modules, with the scale head on or off (off: routed = D_a)."""
        return self.with_options(use_scale=use_scale)

    def with_options(self, **options: Any) -> "Router":
        """The same router sharing its modules, with some of ``use_scale``, ``default_expert``, ``margin``,
        ``scale_experts`` replaced."""
        kw = {"use_scale": self.use_scale, "default_expert": self.default_expert, "margin": self.margin,
              "scale_experts": self.scale_experts, **options}
        r = Router(self.expert_list, self.embedder, self.policy, input_size=self.input_size,
                   min_depth=self.min_depth, max_depth=self.max_depth, **kw)
        return r.eval()

    # --- persistence ------------------------------------------------------------------------------
    def config_json(self) -> dict[str, Any]:
        cfg: dict[str, Any] = {
            "rtdepth_router": FORMAT_VERSION, "experts": [{"name": e.name, "ref": e.ref} for e in self.expert_list],
            "embedding": self.embedder.spec(), "policy": self.policy.config(), "input_size": list(self.input_size),
            "min_depth": self.min_depth, "max_depth": self.max_depth, "use_scale": self.use_scale}
        if self.default_expert is not None:
            cfg.update(default_expert=self.default_expert, margin=self.margin)
        if self.scale_experts is not None:
            cfg["scale_experts"] = list(self.scale_experts)
        return cfg

    def save_pretrained(self, directory: str | os.PathLike, extra: dict[str, Any] | None = None) -> Path:
        """Write ``router.json`` (+ ``extra`` keys) and ``policy.safetensors`` into ``directory``."""
        from safetensors.torch import save_file

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().contiguous() for k, v in self.policy.state_dict().items()}
        with atomic_path(directory / POLICY_FILE) as tmp:
            save_file(state, str(tmp), metadata={"rtdepth_router": str(FORMAT_VERSION)})
        write_json_atomic(directory / ROUTER_FILE, {**self.config_json(), **(extra or {})})
        return directory


class _Decided:
    """A router whose decisions are given: what :func:`predict_batch` runs for :meth:`Router.predict_decided`."""

    def __init__(self, router: Router, decisions: list[RouteDecision]) -> None:
        self.router, self.decisions = router, decisions
        self.input_size, self.uses_focal = router.input_size, router.uses_focal

    def __call__(self, image: torch.Tensor, focal: torch.Tensor | None = None) -> torch.Tensor:
        return self.router.run(image, self.decisions, focal)


def _router_folder(path_or_name: str | os.PathLike) -> Path:
    text = os.fspath(path_or_name)
    p = Path(text)
    if p.exists():
        if (p / ROUTER_FILE).is_file():
            return p
        if (p / "model" / ROUTER_FILE).is_file():  # a `rtdepth route train` run folder
            return p / "model"
        raise FileNotFoundError(f"{p}: not a router folder (no {ROUTER_FILE}, nor model/{ROUTER_FILE})")
    a = asset_path(text)
    if a is not None and (a / ROUTER_FILE).is_file():
        return a
    routers = [n for n in list_assets() if (asset_path(n) / ROUTER_FILE).is_file()]  # type: ignore[operator]
    raise FileNotFoundError(f"{text}: no such router folder, and not a shipped router (shipped: "
                            f"{', '.join(routers) or 'none'})")


def read_router_config(folder: Path) -> dict[str, Any]:
    path = folder / ROUTER_FILE
    try:
        cfg = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(cfg, dict) or cfg.get("rtdepth_router") != FORMAT_VERSION:
        raise ValueError(f"{path}: not an rtdepth router config (needs \"rtdepth_router\": {FORMAT_VERSION})")
    for key in ("experts", "embedding", "policy"):
        if key not in cfg:
            raise ValueError(f"{path}: field {key!r} missing")
    if not isinstance(cfg["experts"], list) or not all(isinstance(e, dict) and "ref" in e for e in cfg["experts"]):
        raise ValueError(f"{path}: 'experts' must be a list of {{\"name\", \"ref\"}} objects")
    return cfg


def load_router(path_or_name: str | os.PathLike, backend: str | None = None, threads: int | None = None) -> Router:
    """Open a router from its folder, a ``route train`` run folder, or the name of a shipped router; ``backend``
    runs each expert on a deploy runtime from its first use (:func:`rtdepth.route.experts.expert_runtime`)."""
    from ..utils import load_safetensors_file

    folder = _router_folder(path_or_name)
    cfg = read_router_config(folder)
    experts = [load_expert(e["ref"], e.get("name"), base=folder, backend=backend, threads=threads)
               for e in cfg["experts"]]
    embedder = build_embedder(cfg["embedding"], base=folder)
    pc = cfg["policy"]
    policy = PolicyNet(int(pc["embed_dim"]), int(pc["num_experts"]), pc.get("hidden", (128,)),
                       float(pc.get("dropout", 0.0)))
    weights = folder / POLICY_FILE
    if not weights.is_file():
        raise FileNotFoundError(f"{weights}: missing (a router folder holds {ROUTER_FILE} and {POLICY_FILE})")
    try:
        policy.load_state_dict(load_safetensors_file(weights, "router policy weights"))
    except RuntimeError as err:
        raise ValueError(f"{weights}: does not match the policy of {folder / ROUTER_FILE} ({err})") from None
    router = Router(experts, embedder, policy, input_size=cfg.get("input_size"), min_depth=cfg.get("min_depth"),
                    max_depth=cfg.get("max_depth"), use_scale=bool(cfg.get("use_scale", True)),
                    default_expert=cfg.get("default_expert"), margin=float(cfg.get("margin", 0.0)),
                    scale_experts=cfg.get("scale_experts"))
    return router.eval()
