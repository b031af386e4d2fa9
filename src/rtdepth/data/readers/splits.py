"""One rule for choosing a split, shared by every command that opens a dataset (``eval``, ``compress``, …).

:func:`resolve_split` turns the split a user asked for into the one to pass to
:func:`rtdepth.data.readers.load_dataset`:

- ``None`` or ``""`` → ``None``, the whole dataset;
- a name, when the dataset at ``root`` has a split structure of its kind → that name (the reader then
  refuses a split it does not have, listing the ones it has);
- a name, when the dataset has **no** split structure at all (a single TUM sequence, a folder dataset
  without ``train.txt``/``val.txt``/``test.txt``, …) → ``None`` and a notice saying that the whole
  dataset is used instead.

What counts as split structure, by kind (the layouts of the readers' module docstrings):

=========  ===========================================================================================
folder     ``{split}.txt`` or any of ``train.txt``, ``val.txt``, ``test.txt`` in root
tum        root is a folder of sequences (sub-folders with ``rgb.txt``), not one sequence
diml       a ``train/`` or ``test/`` folder (or under ``indoor/``)
kitti      root is a folder (a split file is looked up there); root given as a ``.txt`` *is* the list
nyu        a split file or ``{split}/`` folder (sync layout); ``splits.mat`` beside the labelled ``.mat``
=========  ===========================================================================================
"""

from __future__ import annotations

import os
from pathlib import Path


def _folder(root: Path, split: str) -> bool:
    from .folder import SPLITS

    return (root / f"{split}.txt").is_file() or any((root / f"{s}.txt").is_file() for s in SPLITS)


def _tum(root: Path, split: str) -> bool:
    return (root / split / "rgb.txt").is_file() or not (root / "rgb.txt").is_file()


def _diml(root: Path, split: str) -> bool:
    from .diml import SPLITS

    return any((root / s).is_dir() or (root / "indoor" / s).is_dir() for s in SPLITS)


def _kitti(root: Path, split: str) -> bool:
    return not root.is_file()


def _nyu(root: Path, split: str) -> bool:
    from .nyu import MAT_NAME, SPLIT_PATTERNS

    if root.is_file():  # the labelled .mat itself
        return (root.parent / "splits.mat").is_file()
    if (root / MAT_NAME).is_file():
        return (root / "splits.mat").is_file()
    names = {split, "train", "test"}
    return any((root / p.format(split=s)).is_file() for s in names for p in SPLIT_PATTERNS) or any(
        (root / s).is_dir() for s in names)


_HAS_SPLITS = {"folder": _folder, "tum": _tum, "diml": _diml, "kitti": _kitti, "nyu": _nyu}


def has_split_structure(kind: str, root: str | os.PathLike, split: str) -> bool:
    """Whether the ``kind`` dataset at ``root`` is organised in splits (see the module docstring); an unknown
    kind or a missing root answers ``True``, so that the reader's own error is the one reported."""
    path = Path(root)
    check = _HAS_SPLITS.get(kind)
    if check is None or not path.exists():
        return True
    return check(path, split)


def resolve_split(kind: str, root: str | os.PathLike, split: str | None) -> tuple[str | None, str | None]:
    """``(split to open, notice or None)`` for the ``split`` a user asked of the ``kind`` dataset at ``root``.

    ``None``/``""`` → the whole dataset; a dataset without split structure → the whole dataset, with a
    notice naming what was looked for. Example::

        >>> resolve_split("folder", "/data/synth", "")
        (None, None)
    """
    if split is None or split == "":
        return None, None
    if has_split_structure(kind, root, split):
        return split, None
    return None, (f"{root}: this {kind} dataset has no splits (no split files or folders), so split {split!r} "
                  f"is not defined; using the whole dataset")
