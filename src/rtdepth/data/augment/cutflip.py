"""The RMS paper's **CutFlip** augmentations (Table 1, Fig. 1c).

With ``h = W // 2`` columns per half (for odd ``W`` the middle column stays as it is):

- **CutFlip-L** copies the left half, mirrored, onto the right half: ``out[..., W−1−j] = in[..., j]`` for
  ``j < h`` (Fig. 1: ``1-A | 1-A'``).
- **CutFlip-R** copies the right half, mirrored, onto the left half: ``out[..., j] = in[..., W−1−j]`` for
  ``j < h`` (``1-B' | 1-B``).
- **CutFlip-D** "swaps and combines the sides of two arbitrary images", the depth maps "combined and
  structured similarly", "selectively applying Flip to the left or right images": the copied half comes
  from a *second* sample B: side ``"l"`` keeps A's left half and puts B's left half mirrored on the right
  (``1-A | 2-A'``); side ``"r"`` keeps A's right half and puts B's right half mirrored on the left
  (``2-B' | 1-B``). ``mirror=False`` is the plain swap without flipping: A's kept half with B's other
  half in place (``1-A | 2-B`` or ``2-A | 1-B``).

Image, depth and instances are copied exactly (no resampling). The pixels of a copied half are a new,
distinct copy of the objects in it, so their instance ids are remapped to fresh ids (classes carried into
``meta['instance_classes']``). ``K`` is left unchanged: the mirrored half is the pinhole image of the
mirrored scene only when ``cx = (W−1)/2``; for other principal points it is an approximation, like the
paper's. The pose is unchanged (for CutFlip-D it stays A's).
"""

from __future__ import annotations

import numpy as np
import torch

from ._common import (
    RngLike,
    Sample,
    add_note,
    as_rng,
    check_same_size,
    check_sample,
    class_of,
    copy_sample,
    key_like,
    next_free_id,
    present_ids,
    prune_classes,
)

SIDES = ("l", "r")


def _check_side(side: str, fn: str) -> str:
    side = str(side).lower()
    if side not in SIDES:
        raise ValueError(f"{fn}: side must be 'l' or 'r', got {side!r}")
    return side


def _remap(block: torch.Tensor, first_new: int) -> tuple[torch.Tensor, dict[int, int]]:
    """Give every non-zero id in ``block`` a new id ``first_new, first_new+1, …`` (ascending old id)."""
    arr = block.numpy()
    old = [int(v) for v in present_ids(arr).tolist() if v != 0]
    mapping = {o: first_new + k for k, o in enumerate(old)}
    if not old:
        return block.clone(), mapping
    if min(old) >= 0 and max(old) < (1 << 20):  # lookup table
        lut = np.zeros(max(old) + 1, dtype=np.int32)
        lut[old] = list(mapping.values())
        return torch.from_numpy(lut[np.clip(arr, 0, None)]), mapping
    out = np.zeros_like(arr)
    for o, n in mapping.items():
        out[arr == o] = n
    return torch.from_numpy(out), mapping


def _combine(a: Sample, b: Sample, side: str, mirror: bool, note: str) -> Sample:
    """Keep ``a``'s ``side`` half; fill the other half with ``b``'s same-side half mirrored, or (``mirror=False``)
    with ``b``'s pixels of that other half as they are."""
    W = a["image"].shape[-1]
    h = W // 2
    keep_left = side == "l"
    dst_cols = slice(W - h, W) if keep_left else slice(0, h)
    src_cols = (slice(0, h) if keep_left else slice(W - h, W)) if mirror else dst_cols

    def take(t: torch.Tensor) -> torch.Tensor:
        block = t[..., src_cols]
        return torch.flip(block, dims=[-1]) if mirror else block

    out = copy_sample(a)
    for key in ("image", "depth"):
        t = a[key].clone()
        t[..., dst_cols] = take(b[key])
        out[key] = t
    if "instances" in a and "instances" in b:
        block, mapping = _remap(take(b["instances"]), next_free_id(a))
        ins = a["instances"].clone()
        ins[..., dst_cols] = block
        out["instances"] = ins
        classes = out["meta"].get("instance_classes")
        for o, n in mapping.items():
            cls = class_of(b["meta"], o)
            if cls is not None:
                if classes is None:
                    classes = out["meta"]["instance_classes"] = {}
                classes[key_like(a["meta"], n, b["meta"])] = cls
        prune_classes(out["meta"], a["instances"].numpy(), ins.numpy())
    else:
        out.pop("instances", None)  # half of the frame would have unknown objects
    add_note(out, note)
    return out


def cutflip(sample: Sample, side: str) -> Sample:
    """CutFlip-L (``side="l"``: left half mirrored onto the right) or CutFlip-R (``side="r"``)."""
    check_sample(sample, "cutflip")
    side = _check_side(side, "cutflip")
    return _combine(sample, sample, side, True, f"cutflip_{side}")


def cutflip_l(sample: Sample) -> Sample:
    """CutFlip-L: the right half becomes the mirrored left half."""
    return cutflip(sample, "l")


def cutflip_r(sample: Sample) -> Sample:
    """CutFlip-R: the left half becomes the mirrored right half."""
    return cutflip(sample, "r")


def cutflip_d(a: Sample, b: Sample, side: str = "l", *, mirror: bool = True) -> Sample:
    """CutFlip-D: ``a``'s ``side`` half with ``b``'s same-side half (mirrored) on the other side.

    ``side="l"``: ``[A-left | mirror(B-left)]``; ``side="r"``: ``[mirror(B-right) | A-right]``; with
    ``mirror=False``: ``[A-left | B-right]`` and ``[B-left | A-right]``. Instances
    are kept only if both samples have them (B's ids remapped to new ids); K, pose and meta are A's.
    """
    check_sample(a, "cutflip_d (a)")
    check_sample(b, "cutflip_d (b)")
    check_same_size(a, b, "cutflip_d")
    side = _check_side(side, "cutflip_d")
    return _combine(a, b, side, bool(mirror), f"cutflip_d_{side}(src={b['meta'].get('name', '?')})")


def random_cutflip_d(a: Sample, b: Sample, rng: RngLike = None) -> Sample:
    """CutFlip-D with the kept side drawn uniformly from ``l``/``r``."""
    return cutflip_d(a, b, SIDES[int(as_rng(rng).integers(2))])


__all__ = ["SIDES", "cutflip", "cutflip_d", "cutflip_l", "cutflip_r", "random_cutflip_d"]
