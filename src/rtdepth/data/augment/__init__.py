"""Augmentation for depth samples: classical and the RMS paper's Mask, Mask-Scale and CutFlip.

Plain functions (kornia-style: a sample in, a new sample out, the input never modified):

- geometric (image bilinear; depth and instances nearest; K and pose updated): :func:`hflip`,
  :func:`rotate`, :func:`scale`, :func:`focal` (a longer or shorter lens: zoom with depth kept, for canonical-camera models), :func:`translate`, :func:`crop`, and the shared :func:`warp_affine`;
- photometric (image only): :func:`gaussian_noise`, :func:`brightness`, :func:`gamma`, :func:`color`;
- RMS synthetic: :func:`mask`, :func:`mask_scale`, :func:`paste_objects`, :func:`cutflip`,
  :func:`cutflip_l`, :func:`cutflip_r`, :func:`cutflip_d`;
- objects for datasets without masks: :func:`ensure_instances`, :func:`depth_proposals`.

Recipes (``"ori+flip+mask+cutflip"``) and the dataset wrapper: :func:`parse_recipe`,
:class:`AugmentedDataset` (``mode="expand"`` as the paper, or ``mode="random"``).

>>> from rtdepth.data.augment import AugmentedDataset
>>> train = AugmentedDataset(base, "ori+flip+mask+cutflip", mode="expand", seed=0)  # doctest: +SKIP
"""

from .cutflip import cutflip, cutflip_d, cutflip_l, cutflip_r, random_cutflip_d
from .geometric import (
    crop,
    focal,
    hflip,
    random_crop,
    random_focal,
    random_hflip,
    random_rotate,
    random_scale,
    random_translate,
    rotate,
    scale,
    translate,
    warp_affine,
)
from .paste import mask, mask_scale, paste_objects, thing_ids
from .photometric import (
    brightness,
    color,
    gamma,
    gaussian_noise,
    random_brightness,
    random_color,
    random_gamma,
    random_noise,
)
from .proposals import depth_jumps, depth_proposals, ensure_instances, read_instance_png, read_stuff_classes
from .recipe import (
    ALIASES,
    RANDOM_ORDER,
    TECHNIQUES,
    AugmentedDataset,
    AugmentOptions,
    apply_technique,
    canonical_name,
    find_stuff_classes,
    fit_to_frame,
    option_names,
    parse_recipe,
)

__all__ = [
    "ALIASES",
    "RANDOM_ORDER",
    "TECHNIQUES",
    "AugmentOptions",
    "AugmentedDataset",
    "apply_technique",
    "brightness",
    "canonical_name",
    "color",
    "crop",
    "focal",
    "cutflip",
    "cutflip_d",
    "cutflip_l",
    "cutflip_r",
    "depth_jumps",
    "depth_proposals",
    "ensure_instances",
    "find_stuff_classes",
    "fit_to_frame",
    "gamma",
    "gaussian_noise",
    "hflip",
    "mask",
    "mask_scale",
    "option_names",
    "parse_recipe",
    "paste_objects",
    "random_brightness",
    "random_color",
    "random_crop",
    "random_focal",
    "random_cutflip_d",
    "random_gamma",
    "random_hflip",
    "random_noise",
    "random_rotate",
    "random_scale",
    "random_translate",
    "read_instance_png",
    "read_stuff_classes",
    "rotate",
    "scale",
    "thing_ids",
    "translate",
    "warp_affine",
]
