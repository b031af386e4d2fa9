"""Augmentation recipes (the RMS paper's ``ori+flip+mask+cutflip`` notation) and the dataset wrapper.

A recipe is a ``+``-separated list of technique names (case-insensitive, ``-`` = ``_``, a trailing ``.`` as
in the paper's "Ori." is ignored); :func:`parse_recipe` returns canonical names. ``ori`` is the unaugmented
sample. ``cutflip`` (the paper's "CF") is **one of CutFlip-L, -R, -D drawn at random** per sample: the paper
defines the three as "variations" of one technique and its recipes (Table 3) name only "CF", never a
variant; ``cutflip_l``, ``cutflip_r``, ``cutflip_d`` name one variant.

:class:`AugmentedDataset` has the two modes:

- ``mode="expand"`` (the RMS paper's: "72,084 pairs of original RGB images, supplemented by an additional
  72,084 pairs per each applied augmentation technique"): ``len = len(base) × len(recipe)``; item ``i`` is
  technique ``recipe[i // len(base)]`` applied (always) to ``base[i % len(base)]``, ``ori`` = the original;
- ``mode="random"``: ``len = len(base)``; each technique of the recipe except ``ori`` is applied with
  probability ``p`` in the fixed order of :data:`RANDOM_ORDER` (synthetic → geometric → photometric),
  whatever the order written in the recipe, so that a recipe behaves as the set the paper writes.

Every random choice (parameters, whether to apply, the second sample for ``mask``, ``mask_scale``,
``cutflip_d``) comes from ``numpy.random.default_rng([seed, epoch, index])``: the output is a pure function
of (seed, epoch, index), the same in every DataLoader worker as in the main process. Call
:meth:`AugmentedDataset.set_epoch` before iterating an epoch (with non-persistent workers, each epoch's
workers copy the dataset with its current epoch).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
from torch.utils.data import Dataset

from .cutflip import cutflip_l, cutflip_r, random_cutflip_d
from .geometric import hflip, random_crop, random_focal, random_rotate, random_scale, random_translate, warp_affine
from .paste import mask, mask_scale, thing_ids
from .photometric import random_brightness, random_color, random_gamma, random_noise
from ._common import Sample, add_note, check_range, copy_sample
from .proposals import ensure_instances, read_stuff_classes

# canonical name -> short description (also the order of the valid-name listing)
TECHNIQUES: dict[str, str] = {
    "ori": "the original sample, unaugmented",
    "flip": "horizontal flip",
    "rotate": "in-plane rotation (±rotate_degrees)",
    "scale": "zoom about the centre, depth / s",
    "focal": "zoom about the centre, depth kept, fx·s (a longer or shorter lens: for canonical-camera models)",
    "translate": "shift with invalid fill",
    "noise": "Gaussian image noise",
    "brightness": "image brightness factor",
    "gamma": "image gamma",
    "color": "per-channel colour gains and saturation",
    "mask": "RMS Mask: paste objects of another sample",
    "mask_scale": "RMS Mask-Scale: paste resized objects, depth / s",
    "cutflip": "RMS CutFlip: one of cutflip_l / cutflip_r / cutflip_d at random",
    "cutflip_l": "RMS CutFlip-L: left half mirrored onto the right",
    "cutflip_r": "RMS CutFlip-R: right half mirrored onto the left",
    "cutflip_d": "RMS CutFlip-D: half of this sample with the mirrored half of another",
}

ALIASES: dict[str, str] = {
    "original": "ori",
    "hflip": "flip",
    "rot": "rotate",
    "rotation": "rotate",
    "sca": "scale",
    "scaling": "scale",
    "tr": "translate",
    "translation": "translate",
    "noi": "noise",
    "bright": "brightness",
    "colour": "color",
    "maskscale": "mask_scale",
    "cf": "cutflip",
    "cf_l": "cutflip_l",
    "cf_r": "cutflip_r",
    "cf_d": "cutflip_d",
}

# the order in which mode="random" applies techniques: the synthetic ones combine raw samples of the same
# camera first, then geometric, then photometric (noise last, after every colour change)
RANDOM_ORDER: tuple[str, ...] = (
    "mask",
    "mask_scale",
    "cutflip",
    "cutflip_l",
    "cutflip_r",
    "cutflip_d",
    "flip",
    "focal",
    "scale",
    "rotate",
    "translate",
    "brightness",
    "gamma",
    "color",
    "noise",
)

MODES = ("random", "expand")


def _valid_names() -> str:
    aliases = ", ".join(f"{a}={c}" for a, c in ALIASES.items())
    return f"valid names: {', '.join(TECHNIQUES)} (aliases: {aliases})"


def canonical_name(name: str) -> str:
    """The canonical technique name for ``name`` (aliases, case, ``-``/space and a trailing ``.`` folded)."""
    key = str(name).strip().lower().rstrip(".").strip().replace("-", "_").replace(" ", "_")
    key = ALIASES.get(key, key)
    if key not in TECHNIQUES:
        raise ValueError(f"unknown augmentation {name!r}; {_valid_names()}")
    return key


def parse_recipe(text: str | Sequence[str]) -> list[str]:
    """Parse ``"ori+flip+mask+cutflip"`` (or a list of names) into canonical names, in the order written.

    Unknown names, empty entries and duplicates raise ``ValueError`` listing the valid names.
    """
    if isinstance(text, str):
        parts = text.split("+")
    elif isinstance(text, Sequence):
        parts = list(text)
    else:
        raise TypeError(f"recipe must be a string like 'ori+flip+mask' or a list of names, got {type(text).__name__}")
    if not parts or all(not str(p).strip() for p in parts):
        raise ValueError(f"empty augmentation recipe {text!r}; {_valid_names()}")
    names: list[str] = []
    for p in parts:
        if not str(p).strip():
            raise ValueError(f"recipe {text!r} has an empty entry (two '+' in a row?); {_valid_names()}")
        name = canonical_name(p)
        if name in names:
            raise ValueError(f"recipe {text!r} names {name!r} twice")
        names.append(name)
    return names


@dataclass(frozen=True)
class AugmentOptions:
    """Parameters of the techniques (defaults: EMTNet's where it gives them; the RMS paper gives none).

    Ranges are ``(min, max)``; ``min_object_area`` and the ``proposal_*_area`` values are fractions of the
    image area; ``crop_size`` ``(H, W)``, when set, randomly crops every output (after the recipe).
    """

    rotate_degrees: float = 2.5
    scale_range: tuple[float, float] = (0.8, 1.25)
    focal_range: tuple[float, float] = (1.0, 1.4)
    translate_frac: float = 0.1
    noise_std_range: tuple[float, float] = (0.005, 0.03)
    brightness_range: tuple[float, float] = (0.9, 1.1)
    gamma_range: tuple[float, float] = (0.9, 1.1)
    color_range: tuple[float, float] = (0.9, 1.1)
    saturation_range: tuple[float, float] = (1.0, 1.0)
    mask_scale_range: tuple[float, float] = (0.5, 1.5)
    max_objects: int | None = None
    min_object_area: float = 5e-4
    respect_occlusion: bool = False
    stuff_classes: tuple[str, ...] | None = None
    mask_dir: str | None = None
    proposal_jump: float = 0.1
    proposal_min_area: float = 0.002
    proposal_max_area: float = 0.3
    cutflip_variants: tuple[str, ...] = ("l", "r", "d")
    crop_size: tuple[int, int] | None = None
    source_tries: int = 5

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen dataclass)
        if not (math.isfinite(self.rotate_degrees) and self.rotate_degrees >= 0):
            raise ValueError(f"rotate_degrees must be >= 0, got {self.rotate_degrees}")
        for name, low in (
            ("scale_range", 1e-6),
            ("focal_range", 1e-6),
            ("noise_std_range", 0.0),
            ("brightness_range", 0.0),
            ("gamma_range", 1e-6),
            ("color_range", 0.0),
            ("saturation_range", 0.0),
            ("mask_scale_range", 1e-3),
        ):
            set_(name, check_range(getattr(self, name), name, low=low))
        if not (0 <= self.translate_frac <= 1):
            raise ValueError(f"translate_frac must lie in [0, 1], got {self.translate_frac}")
        if self.max_objects is not None:
            if int(self.max_objects) < 0:
                raise ValueError(f"max_objects must be >= 0 or None, got {self.max_objects}")
            set_("max_objects", int(self.max_objects))
        if not (0 <= self.min_object_area < 1):
            raise ValueError(f"min_object_area is a fraction of the image in [0, 1), got {self.min_object_area}")
        if self.stuff_classes is not None:
            if isinstance(self.stuff_classes, str):
                raise ValueError(f"stuff_classes must be a list of class names, got the string {self.stuff_classes!r}")
            set_("stuff_classes", tuple(str(s) for s in self.stuff_classes))
        variants = tuple(str(v).lower() for v in self.cutflip_variants)
        if not variants or any(v not in ("l", "r", "d") for v in variants):
            raise ValueError(f"cutflip_variants must be a non-empty subset of ('l', 'r', 'd'), got {self.cutflip_variants}")
        set_("cutflip_variants", variants)
        if self.crop_size is not None:
            cs = tuple(int(v) for v in self.crop_size)
            if len(cs) != 2 or min(cs) <= 0:
                raise ValueError(f"crop_size must be (H, W) with positive sizes, got {self.crop_size}")
            set_("crop_size", cs)
        if int(self.source_tries) < 1:
            raise ValueError(f"source_tries must be >= 1, got {self.source_tries}")

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> "AugmentOptions":
        """Build from keyword options; unknown keys raise ``ValueError`` listing the valid ones."""
        unknown = sorted(set(kwargs) - set(option_names()))
        if unknown:
            raise ValueError(f"unknown augmentation option(s) {unknown}; valid: {option_names()}")
        return cls(**kwargs)

    def proposal_options(self) -> dict[str, float]:
        return {"jump": self.proposal_jump, "min_area": self.proposal_min_area, "max_area": self.proposal_max_area}


def option_names() -> list[str]:
    """Names of the options accepted by :class:`AugmentOptions` / :class:`AugmentedDataset`."""
    return [f.name for f in dataclasses.fields(AugmentOptions)]


SourceFn = Callable[[], Sample]


def fit_to_frame(src: Sample, height: int, width: int) -> Sample:
    """Centre ``src`` in a ``height × width`` frame by an integer shift (crop or invalid padding).

    Used for the second sample of mask / mask_scale / cutflip_d when a dataset's frames differ slightly
    in size (raw KITTI: 1242×375, 1241×376, 1224×370, …): pixels keep their place relative to the centre.
    """
    h, w = src["image"].shape[1:]
    if (h, w) == (height, width):
        return src
    tx, ty = (width - w) // 2, (height - h) // 2
    return warp_affine(src, np.array([[1.0, 0.0, tx], [0.0, 1.0, ty]]), (height, width))


def _draw_things(
    draw_source: SourceFn, options: AugmentOptions, stuff: Sequence[str], min_area: int, size: tuple[int, int]
) -> Sample | None:
    """Draw up to ``source_tries`` samples until one has a pasteable thing object; ``None`` if none has."""
    for _ in range(int(options.source_tries)):
        src = ensure_instances(draw_source(), options.mask_dir, **options.proposal_options())
        src = fit_to_frame(src, *size)
        if thing_ids(src, stuff, min_area):
            return src
    return None


def apply_technique(
    name: str,
    sample: Sample,
    rng: np.random.Generator,
    options: AugmentOptions | None = None,
    draw_source: SourceFn | None = None,
    stuff: Sequence[str] = (),
) -> Sample:
    """Apply technique ``name`` (canonical or alias) to ``sample`` with parameters drawn from ``rng``.

    ``draw_source()`` returns a second sample of the dataset (needed by mask, mask_scale, cutflip_d and
    cutflip when it draws D); a source of another size is centred in this frame (:func:`fit_to_frame`).
    When no source sample with a thing object is found in ``source_tries``
    draws, mask/mask_scale return the sample unchanged and log ``mask(no objects)`` in ``meta['augment']``.
    """
    name = canonical_name(name)
    opt = options or AugmentOptions()
    if name == "ori":
        return sample
    if name == "flip":
        return hflip(sample)
    if name == "rotate":
        return random_rotate(sample, rng, opt.rotate_degrees)
    if name == "scale":
        return random_scale(sample, rng, opt.scale_range)
    if name == "focal":
        return random_focal(sample, rng, opt.focal_range)
    if name == "translate":
        return random_translate(sample, rng, opt.translate_frac)
    if name == "noise":
        return random_noise(sample, rng, opt.noise_std_range)
    if name == "brightness":
        return random_brightness(sample, rng, opt.brightness_range)
    if name == "gamma":
        return random_gamma(sample, rng, opt.gamma_range)
    if name == "color":
        return random_color(sample, rng, opt.color_range, opt.saturation_range)
    if name == "cutflip":
        name = "cutflip_" + opt.cutflip_variants[int(rng.integers(len(opt.cutflip_variants)))]
    if name == "cutflip_l":
        return cutflip_l(sample)
    if name == "cutflip_r":
        return cutflip_r(sample)
    if draw_source is None:
        raise ValueError(f"augmentation {name!r} needs a second sample: pass draw_source")
    H, W = (int(v) for v in sample["image"].shape[1:])
    if name == "cutflip_d":
        return random_cutflip_d(sample, fit_to_frame(draw_source(), H, W), rng)
    min_area = max(1, int(math.ceil(opt.min_object_area * H * W)))
    src = _draw_things(draw_source, opt, stuff, min_area, (H, W))
    if src is None:
        out = copy_sample(sample)
        add_note(out, f"{name}(no objects)")
        return out
    common = dict(stuff=stuff, max_objects=opt.max_objects, min_area=min_area, respect_occlusion=opt.respect_occlusion)
    if name == "mask":
        return mask(sample, src, rng, **common)
    return mask_scale(sample, src, rng, scale_range=opt.mask_scale_range, **common)


def find_stuff_classes(dataset: Any) -> tuple[str, ...]:
    """Stuff classes of a dataset: its ``stuff_classes`` or ``stuff`` attribute, else ``ROOT/dataset.json``
    (``"stuff"``) for a dataset with a ``root`` attribute; wrappers with ``.dataset`` (``Subset``) are
    unwrapped. Empty when none is found (every object is then a thing)."""
    seen = 0
    while dataset is not None and seen < 8:
        for attr in ("stuff_classes", "stuff"):
            v = getattr(dataset, attr, None)
            if isinstance(v, (list, tuple)) and all(isinstance(s, str) for s in v):
                return tuple(v)
        root = getattr(dataset, "root", None)
        if isinstance(root, (str, bytes)) or hasattr(root, "__fspath__"):
            stuff = read_stuff_classes(root)
            if stuff:
                return stuff
        dataset = getattr(dataset, "dataset", None)
        seen += 1
    return ()


class AugmentedDataset(Dataset):
    """Wrap a contract dataset with an augmentation recipe (modes and determinism in the module docstring).

    ``technique_options`` are the fields of :class:`AugmentOptions` (e.g. ``rotate_degrees=2.5``,
    ``mask_scale_range=(0.5, 1.5)``, ``respect_occlusion=True``, ``stuff_classes=["wall", "floor"]``,
    ``mask_dir="masks/"``, ``crop_size=(160, 224)``). ``p`` is used by ``mode="random"`` only. Every output
    has ``meta['augment']`` (``""`` for the original): the ``+``-joined log of what was applied.
    """

    def __init__(
        self,
        base: Dataset,
        recipe: str | Sequence[str],
        mode: str = "random",
        p: float = 0.5,
        seed: int = 0,
        **technique_options: Any,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not (0.0 <= float(p) <= 1.0):
            raise ValueError(f"p must lie in [0, 1], got {p}")
        if not hasattr(base, "__getitem__") or not hasattr(base, "__len__"):
            raise TypeError(f"base must be a map-style dataset (__getitem__ and __len__), got {type(base).__name__}")
        self.base = base
        self.recipe = parse_recipe(recipe)
        self.mode = mode
        self.p = float(p)
        self.seed = int(seed)
        self.epoch = 0
        self.options = AugmentOptions.from_kwargs(**technique_options)
        self.stuff = self.options.stuff_classes if self.options.stuff_classes is not None else find_stuff_classes(base)
        self._random_steps = [t for t in RANDOM_ORDER if t in self.recipe]

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch: the augmentation of item ``i`` depends on ``(seed, epoch, i)`` only."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        n = len(self.base)
        return n * len(self.recipe) if self.mode == "expand" else n

    def technique_of(self, index: int) -> str:
        """The technique that ``mode="expand"`` applies to item ``index``."""
        return self.recipe[self._check_index(index) // len(self.base)] if self.mode == "expand" else "random"

    def _check_index(self, index: int) -> int:
        n = len(self)
        i = int(index)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"index {index} out of range for AugmentedDataset of length {n}")
        return i

    def rng(self, index: int) -> np.random.Generator:
        """The generator for item ``index`` in the current epoch."""
        return np.random.default_rng([self.seed, self.epoch, int(index)])

    def __getitem__(self, index: int) -> Sample:
        i = self._check_index(index)
        n = len(self.base)
        j = i % n
        g = self.rng(i)

        def draw_source() -> Sample:
            if n == 1:
                return self.base[0]
            k = int(g.integers(n - 1))
            return self.base[k + 1 if k >= j else k]  # any item but j

        sample = copy_sample(self.base[j])
        if self.mode == "expand":
            steps = [self.recipe[i // n]]
        else:
            steps = [t for t in self._random_steps if g.random() < self.p]
        for t in steps:
            sample = apply_technique(t, sample, g, self.options, draw_source, self.stuff)
        if self.options.crop_size is not None:
            sample = random_crop(sample, self.options.crop_size, g)
        # keys every output carries, so that samples with and without an augmentation batch alike
        sample["meta"].setdefault("augment", "")
        if "rotate" in self.recipe:
            sample["meta"].setdefault("rotation_deg", 0.0)
        return sample

    def __repr__(self) -> str:
        return (
            f"AugmentedDataset(recipe={'+'.join(self.recipe)!r}, mode={self.mode!r}, p={self.p}, seed={self.seed}, "
            f"epoch={self.epoch}, len={len(self)})"
        )


__all__ = [
    "ALIASES",
    "AugmentOptions",
    "AugmentedDataset",
    "MODES",
    "RANDOM_ORDER",
    "TECHNIQUES",
    "apply_technique",
    "canonical_name",
    "find_stuff_classes",
    "fit_to_frame",
    "option_names",
    "parse_recipe",
]
