"""Sparse storage of pruned weights: a safetensors file that stores a pruned tensor as a bit mask + its non-zeros.

Zeros written densely do not shrink a file; this format does. For a tensor ``w`` with ``n`` elements, ``z`` of
them zero, stored with ``b`` bytes per element:

    dense  = n·b bytes
    sparse = ⌈n/8⌉ (the mask, ``numpy.packbits`` of ``w ≠ 0`` in C order) + (n − z)·b (the non-zeros, C order)

so a tensor is stored sparsely only when that is smaller, i.e. when its sparsity z/n exceeds about 1/(8b)
(3.1 % for fp32, 6.3 % for fp16); every other tensor is stored as is. Tensor ``name`` becomes the two
entries ``name::mask`` (uint8) and ``name::values``; the file's metadata holds ``rtdepth.sparse`` (the format
version), ``rtdepth.shapes`` (JSON: name → shape of each sparse tensor) and whatever the writer adds (the model
config, so that :func:`rtdepth.deploy.prune.load_sparse_model` can rebuild the model). Re-densifying is exact:
every value comes back bit for bit, except −0.0, which is a zero and comes back as +0.0.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Mapping

import numpy as np
import torch

from ..utils import atomic_path

SPARSE_FORMAT = "1"
MASK_SUFFIX = "::mask"
VALUES_SUFFIX = "::values"
_META_FORMAT = "rtdepth.sparse"
_META_SHAPES = "rtdepth.shapes"


class SparseFormatError(ValueError):
    """A sparse weights file is malformed; the message names the file and the entry."""


def sparse_nbytes(numel: int, nonzeros: int, itemsize: int) -> int:
    """Bytes of the sparse encoding of one tensor: ``⌈numel/8⌉ + nonzeros·itemsize``."""
    return (numel + 7) // 8 + nonzeros * itemsize


def encode_sparse(tensor: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(mask, values)``: the packed bit mask of ``tensor ≠ 0`` (uint8, ``⌈n/8⌉`` bytes, C order, MSB first)
    and the non-zero values in C order (same dtype as ``tensor``)."""
    flat = tensor.detach().cpu().contiguous().reshape(-1)
    nz = flat != 0
    mask = torch.from_numpy(np.packbits(nz.numpy()))
    return mask, flat[nz].clone()


def decode_sparse(mask: torch.Tensor, values: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Inverse of :func:`encode_sparse`: a dense tensor of ``shape`` with ``values`` where the mask bit is set."""
    n = int(np.prod(shape)) if len(shape) else 1
    if mask.dtype != torch.uint8 or mask.ndim != 1 or mask.numel() != (n + 7) // 8:
        raise SparseFormatError(f"mask must be uint8 [{(n + 7) // 8}] for shape {list(shape)}, got "
                                f"{mask.dtype} {list(mask.shape)}")
    bits = torch.from_numpy(np.unpackbits(mask.numpy(), count=n).astype(bool))
    if int(bits.sum()) != values.numel():
        raise SparseFormatError(f"mask has {int(bits.sum())} set bits but there are {values.numel()} values")
    out = torch.zeros(n, dtype=values.dtype)
    out[bits] = values
    return out.reshape(shape)


def save_sparse_state(state: Mapping[str, torch.Tensor], path: str | os.PathLike,
                      metadata: Mapping[str, str] | None = None) -> dict[str, int]:
    """Write ``state`` to ``path`` (safetensors), each floating-point tensor sparsely when that is smaller.

    Returns ``{"dense_bytes": …, "sparse_bytes": …, "sparse_tensors": k, "file_bytes": …}``: the payload of
    the state stored densely, as stored here, how many tensors were stored sparsely, and the file's size.
    """
    from safetensors.torch import save_file

    out: dict[str, torch.Tensor] = {}
    shapes: dict[str, list[int]] = {}
    dense_bytes = sparse_bytes = 0
    for name, t in state.items():
        if MASK_SUFFIX in name or VALUES_SUFFIX in name:
            raise ValueError(f"tensor name {name!r} contains a reserved suffix ({MASK_SUFFIX}, {VALUES_SUFFIX})")
        t = t.detach().cpu().contiguous()
        nbytes = t.numel() * t.element_size()
        dense_bytes += nbytes
        if t.is_floating_point() and t.numel() > 0:
            nnz = int(torch.count_nonzero(t))
            cost = sparse_nbytes(t.numel(), nnz, t.element_size())
            if cost < nbytes:
                mask, values = encode_sparse(t)
                out[name + MASK_SUFFIX] = mask
                out[name + VALUES_SUFFIX] = values
                shapes[name] = list(t.shape)
                sparse_bytes += cost
                continue
        out[name] = t
        sparse_bytes += nbytes
    meta = {str(k): str(v) for k, v in (metadata or {}).items()}
    meta[_META_FORMAT] = SPARSE_FORMAT
    meta[_META_SHAPES] = json.dumps(shapes)
    path = Path(path)
    with atomic_path(path) as tmp:
        save_file(out, str(tmp), metadata=meta)
    return {"dense_bytes": dense_bytes, "sparse_bytes": sparse_bytes, "sparse_tensors": len(shapes),
            "file_bytes": path.stat().st_size}


def read_sparse_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The metadata of a sparse weights file (raises :class:`SparseFormatError` if it is not one)."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such sparse weights file")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = dict(f.metadata() or {})
    except Exception as err:  # safetensors raises its own error types for corrupt files
        raise SparseFormatError(f"{path}: not a readable safetensors file ({err})") from err
    if meta.get(_META_FORMAT) != SPARSE_FORMAT:
        raise SparseFormatError(f"{path}: not an rtdepth sparse weights file (metadata {_META_FORMAT!r} is "
                                f"{meta.get(_META_FORMAT)!r}, expected {SPARSE_FORMAT!r})")
    return meta


def load_sparse_state(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Read a file written by :func:`save_sparse_state` and re-densify every sparse tensor (exactly)."""
    from safetensors.torch import load_file

    path = Path(path)
    meta = read_sparse_metadata(path)
    try:
        shapes = json.loads(meta[_META_SHAPES])
    except (KeyError, json.JSONDecodeError) as err:
        raise SparseFormatError(f"{path}: bad {_META_SHAPES!r} metadata ({err})") from err
    raw = load_file(str(path))
    state: dict[str, torch.Tensor] = {}
    for name, t in raw.items():
        if name.endswith(MASK_SUFFIX) or name.endswith(VALUES_SUFFIX):
            continue
        state[name] = t
    for name, shape in shapes.items():
        try:
            mask, values = raw[name + MASK_SUFFIX], raw[name + VALUES_SUFFIX]
        except KeyError as err:
            raise SparseFormatError(f"{path}: sparse tensor {name!r} lacks its entry {err.args[0]!r}") from None
        try:
            state[name] = decode_sparse(mask, values, tuple(int(s) for s in shape))
        except SparseFormatError as err:
            raise SparseFormatError(f"{path}: tensor {name!r}: {err}") from None
    return state


__all__ = [
    "SparseFormatError",
    "decode_sparse",
    "encode_sparse",
    "load_sparse_state",
    "read_sparse_metadata",
    "save_sparse_state",
    "sparse_nbytes",
]
