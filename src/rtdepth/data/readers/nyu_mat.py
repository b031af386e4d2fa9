"""The labelled NYU Depth v2 file ``nyu_depth_v2_labeled.mat`` (MATLAB v7.3 = HDF5), read with h5py.

MATLAB stores arrays column-major, so h5py sees the axes reversed: ``images`` is ``[N,3,W,H]`` uint8,
``depths`` ``[N,W,H]`` float metres, ``labels`` / ``instances`` ``[N,W,H]``; one frame's image is
``images[i].transpose(2, 1, 0)`` → ``[H,W,3]`` and its depth ``depths[i].T`` → ``[H,W]``. ``names`` is a
cell array of class names (HDF5 object references to uint16 character arrays); label ``c`` ≥ 1 is
``names[c − 1]``. The standard split lives in ``splits.mat`` (``trainNdxs`` 795, ``testNdxs`` 654, 1-based).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..io import DataError

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _h5py() -> Any:
    try:
        import h5py
    except ImportError:  # pragma: no cover - h5py is in the [data] extra
        raise ImportError("reading NYU .mat files needs h5py: pip install 'rtdepth[data]'") from None
    return h5py


def is_hdf5(path: Path) -> bool:
    """True when ``path`` starts with the HDF5 signature (MATLAB v7.3 files have a 512-byte header first)."""
    with open(path, "rb") as f:
        head = f.read(520)
    return head[:8] == HDF5_SIGNATURE or head[512:520] == HDF5_SIGNATURE


class LabeledMat:
    """Lazy, fork-safe access to one labelled .mat file: the handle is opened per process on first use."""

    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.is_file():
            raise DataError(f"{path}: NYU labelled .mat file not found")
        if not is_hdf5(path):
            raise DataError(f"{path}: not a MATLAB v7.3 (HDF5) file")
        self._file: Any = None
        self._pid = -1
        f = self.file
        for key in ("images", "depths"):
            if key not in f:
                raise DataError(f"{path}: dataset {key!r} missing")
        images, depths = f["images"], f["depths"]
        if images.ndim != 4 or images.shape[1] != 3:
            raise DataError(f"{path}: 'images' must be [N,3,W,H] (MATLAB H×W×3×N), got shape {images.shape}")
        if images.dtype != np.uint8:
            raise DataError(f"{path}: 'images' must be uint8, got {images.dtype}")
        n, _, w, h = images.shape
        if depths.shape != (n, w, h):
            raise DataError(f"{path}: 'depths' shape {depths.shape} does not match 'images' {images.shape}")
        for key in ("labels", "instances"):
            if key in f and f[key].shape != (n, w, h):
                raise DataError(f"{path}: {key!r} shape {f[key].shape} does not match 'images' {images.shape}")
        self.size = n
        self.has_labels = "labels" in f
        self.has_instances = "instances" in f
        self.names = read_cellstr(f, "names") if "names" in f else []

    @property
    def file(self) -> Any:
        if self._file is None or self._pid != os.getpid():
            self._file = _h5py().File(self.path, "r")
            self._pid = os.getpid()
        return self._file

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_file"], state["_pid"] = None, -1
        return state

    def frame(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(rgb [H,W,3] uint8, depth [H,W] float32 m, labels [H,W] or None, instances [H,W] or None)``."""
        f = self.file
        rgb = np.ascontiguousarray(f["images"][index].transpose(2, 1, 0))
        depth = np.ascontiguousarray(f["depths"][index].T, dtype=np.float32)
        labels = np.ascontiguousarray(f["labels"][index].T) if self.has_labels else None
        inst = np.ascontiguousarray(f["instances"][index].T) if self.has_instances else None
        return rgb, depth, labels, inst


def read_cellstr(f: Any, key: str) -> list[str]:
    """A MATLAB cell array of strings in a v7.3 file: references to uint16 character arrays."""
    refs = np.asarray(f[key]).ravel()
    return ["".join(chr(int(c)) for c in np.asarray(f[ref]).ravel()) for ref in refs]


def object_ids(labels: np.ndarray | None, instances: np.ndarray | None) -> tuple[np.ndarray, dict[int, int]]:
    """Per-object ids from NYU's class ``labels`` and per-class ``instances`` maps.

    NYU numbers instances within each class, so one object is a pair (label, instance); pixels with label
    ≥ 1 get id k = 1, 2, … for the pairs in sorted order, label 0 (unlabelled) stays background 0. With
    only one of the maps, its values are the ids. Returns ``(ids int32 [H,W], {id: label})`` (label 0 when
    the class is unknown).
    """
    if labels is None and instances is None:
        raise ValueError("object_ids needs labels or instances")
    if labels is None or instances is None:
        ids = np.asarray(labels if labels is not None else instances).astype(np.int32)
        classes = {int(v): (int(v) if labels is not None else 0) for v in np.unique(ids) if v > 0}
        return ids, classes
    labels = np.asarray(labels).astype(np.int64)
    instances = np.asarray(instances).astype(np.int64)
    fg = labels > 0
    ids = np.zeros(labels.shape, dtype=np.int32)
    if not fg.any():
        return ids, {}
    pairs, inverse = np.unique(np.stack([labels[fg], instances[fg]], axis=1), axis=0, return_inverse=True)
    ids[fg] = inverse.ravel().astype(np.int32) + 1
    return ids, {k + 1: int(pairs[k, 0]) for k in range(len(pairs))}


def read_split_indices(path: Path, split: str, size: int) -> list[int]:
    """0-based indices of ``split`` ("train" or "test") from NYU's ``splits.mat`` (v5 via SciPy, or v7.3)."""
    key = {"train": "trainNdxs", "test": "testNdxs"}.get(split)
    if key is None:
        raise DataError(f"{path}: NYU labelled split must be 'train' or 'test', got {split!r}")
    if not path.is_file():
        raise DataError(f"{path}: NYU splits file not found (needed for split {split!r}; or pass indices=)")
    if is_hdf5(path):
        with _h5py().File(path, "r") as f:
            if key not in f:
                raise DataError(f"{path}: variable {key!r} missing")
            values = np.asarray(f[key])
    else:
        try:
            from scipy.io import loadmat
        except ImportError:  # pragma: no cover - scipy is in the [dev] extra
            raise ImportError("reading a MATLAB v5 splits.mat needs scipy: pip install scipy") from None
        try:
            data = loadmat(str(path))
        except Exception as exc:  # scipy raises several types for malformed files
            raise DataError(f"{path}: cannot read MATLAB file ({exc})") from exc
        if key not in data:
            raise DataError(f"{path}: variable {key!r} missing")
        values = np.asarray(data[key])
    indices = values.astype(np.int64).ravel() - 1
    bad = indices[(indices < 0) | (indices >= size)]
    if bad.size:
        raise DataError(f"{path}: {key} has indices outside 1..{size}: {(bad[:5] + 1).tolist()}")
    return indices.tolist()
