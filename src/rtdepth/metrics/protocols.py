"""Evaluation protocols: which pixels count (a crop of the image) and which depths count (a range).

A :class:`Protocol` names a crop and a depth range. A ground-truth pixel is *valid* when it is finite,
``min_depth < gt < max_depth`` and inside the crop; predictions are clamped to ``[min_depth, max_depth]``.

=================  ===================================================================  ==============
name               crop (rows, cols) of an H×W image                                    depth range
=================  ===================================================================  ==============
``none``           the whole image                                                      1e-3 – ∞ m
``kitti_eigen``    Garg crop: rows [⌊0.40810811·H⌋, ⌊0.99189189·H⌋),                    1e-3 – 80 m
                   cols [⌊0.03594771·W⌋, ⌊0.96405229·W⌋)  (BTS / AdaBins ``garg_crop``)
``kitti_kb``       KB crop: rows [H−352, H), cols [⌊(W−1216)/2⌋, +1216)                 1e-3 – 80 m
``nyu``            Eigen crop rows [45, 471), cols [41, 601) at 480×640; other sizes    1e-3 – 10 m
                   scale it (rounded half up): rows [⌊45·H/480 + ½⌋, ⌊471·H/480 + ½⌋),
                   cols [⌊41·W/640 + ½⌋, ⌊601·W/640 + ½⌋)
=================  ===================================================================  ==============

``kitti_kb``, exactly: BTS/AdaBins ``--do_kb_crop`` crops the *input* to 352×1216 (bottom rows, centred
columns) before inference. Here the protocol evaluates only the pixels of that KB region, on gt and
prediction given at the same (full or already-cropped) size, with 1e-3 < gt < 80. An image that is already
352×1216 is therefore evaluated whole. BTS's published KITTI numbers instead paste the KB-cropped prediction
back into a full-size canvas and apply the *Garg* crop; to reproduce those, paste the prediction back and use
``kitti_eigen`` (on 375×1242 KITTI frames the Garg crop lies inside the KB region, so the two agree there).
Images smaller than 352×1216 are refused for ``kitti_kb``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

#: ``(row_start, row_stop, col_start, col_stop)`` of a crop
CropBox = tuple[int, int, int, int]

KB_HEIGHT, KB_WIDTH = 352, 1216
NYU_SIZE = (480, 640)
NYU_EIGEN_CROP = (45, 471, 41, 601)


def full_box(height: int, width: int) -> CropBox:
    """The whole image."""
    return 0, height, 0, width


def garg_crop(height: int, width: int) -> CropBox:
    """Garg et al.'s KITTI crop, with the fractions and ``int()`` truncation of the BTS/AdaBins code."""
    return (int(0.40810811 * height), int(0.99189189 * height),
            int(0.03594771 * width), int(0.96405229 * width))


def kb_crop(height: int, width: int) -> CropBox:
    """The KITTI benchmark crop: the bottom 352 rows, the 1216 centre columns (BTS ``do_kb_crop``)."""
    if height < KB_HEIGHT or width < KB_WIDTH:
        raise ValueError(f"protocol kitti_kb needs images of at least {KB_WIDTH}x{KB_HEIGHT} (WxH), "
                         f"got {width}x{height}")
    top = height - KB_HEIGHT
    left = (width - KB_WIDTH) // 2
    return top, top + KB_HEIGHT, left, left + KB_WIDTH


def nyu_eigen_crop(height: int, width: int) -> CropBox:
    """Eigen's NYU crop ``[45:471, 41:601]`` at 480×640, scaled proportionally (rounded half up) otherwise."""
    r0, r1, c0, c1 = NYU_EIGEN_CROP
    h0, w0 = NYU_SIZE
    def half_up(x: float) -> int:
        return int(math.floor(x + 0.5))

    return (half_up(r0 * height / h0), half_up(r1 * height / h0),
            half_up(c0 * width / w0), half_up(c1 * width / w0))


@dataclass(frozen=True)
class Protocol:
    """An evaluation protocol: a crop function ``(H, W) -> CropBox`` and a valid depth range in metres."""

    name: str
    min_depth: float
    max_depth: float
    crop: Callable[[int, int], CropBox]
    description: str = ""

    def crop_box(self, height: int, width: int) -> CropBox:
        """The crop of an ``height × width`` image, checked to be non-empty and inside the image."""
        box = self.crop(height, width)
        r0, r1, c0, c1 = box
        if not (0 <= r0 < r1 <= height and 0 <= c0 < c1 <= width):
            raise ValueError(f"protocol {self.name!r}: crop {box} is empty or outside a {height}x{width} image")
        return box

    def limits(self, min_depth: float | None = None, max_depth: float | None = None) -> tuple[float, float]:
        """The depth range to use: explicit values override the protocol's; checked ``0 < min < max``."""
        lo = self.min_depth if min_depth is None else float(min_depth)
        hi = self.max_depth if max_depth is None else float(max_depth)
        if not (lo > 0 and hi > lo) or math.isnan(hi):
            raise ValueError(f"need 0 < min_depth < max_depth, got min_depth={lo}, max_depth={hi}")
        return lo, hi


PROTOCOLS: dict[str, Protocol] = {
    "none": Protocol("none", 1e-3, math.inf, full_box, "whole image, gt > 1e-3"),
    "kitti_eigen": Protocol("kitti_eigen", 1e-3, 80.0, garg_crop, "KITTI Eigen split: Garg crop, 1e-3-80 m"),
    "kitti_kb": Protocol("kitti_kb", 1e-3, 80.0, kb_crop, "KITTI KB crop region (352x1216), 1e-3-80 m"),
    "nyu": Protocol("nyu", 1e-3, 10.0, nyu_eigen_crop, "NYU Depth v2: Eigen crop 45:471, 41:601, 1e-3-10 m"),
}


def get_protocol(protocol: str | Protocol) -> Protocol:
    """Look a protocol up by name (or pass a :class:`Protocol` through)."""
    if isinstance(protocol, Protocol):
        return protocol
    try:
        return PROTOCOLS[protocol]
    except (KeyError, TypeError):
        raise ValueError(f"unknown protocol {protocol!r}; choose from {sorted(PROTOCOLS)}") from None
