"""What ``predict`` reads: images and videos given directly or found in folders, and their frames.

:func:`scan_inputs` walks the inputs once and sorts every entry into one of three lists:

- **sources** — images (``IMAGE_EXTS``) and videos (``VIDEO_EXTS``), given directly or found recursively
  in a folder, each with an output stem: the path relative to its input folder without extension, made
  unique (``x.jpg`` and ``x.png`` in one folder → ``x`` and ``x_2``);
- **errors** — inputs that should have been read and cannot: a missing path, a broken or looping symbolic
  link, a file given by name that is neither an image nor a video, a folder without any. They count as
  failed inputs;
- **ignored** — other files met inside folders (``notes.txt``) and folders skipped on purpose (the output
  folder, when it lies inside an input folder). Reported, not failures.

:func:`iter_frame_items` decodes the frames (one for an image, every frame of a video, named
``STEM_000123``) and can skip the decode of frames a caller already has (``is_done``).
"""

from __future__ import annotations

import errno
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import cv2
import numpy as np

from ..data.io import DataError, pixel_limit, read_rgb

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")


@dataclass(frozen=True)
class Source:
    kind: str  # "image" or "video"
    path: Path
    name: str  # output stem (may contain sub-folders for files found in a folder)


@dataclass(frozen=True)
class Scan:
    """The result of :func:`scan_inputs` (see the module docstring)."""

    sources: list[Source]
    errors: list[str]
    ignored: list[str]


def _link_problem(path: Path) -> str | None:
    """Why the symbolic link ``path`` cannot be followed (``None`` when it can)."""
    try:
        path.stat()
    except FileNotFoundError:
        return f"broken symbolic link (points to {os.readlink(path)!r}, which does not exist)"
    except OSError as err:
        if err.errno == errno.ELOOP:
            return "symbolic link loop (the link leads back to itself)"
        return f"cannot follow symbolic link ({err.strerror})"
    return None


def _media_kind(path: Path) -> str | None:
    suffix = path.suffix.lower()
    return "image" if suffix in IMAGE_EXTS else "video" if suffix in VIDEO_EXTS else None


def _walk(root: Path, exclude: set[tuple[int, int]]) -> Iterator[tuple[Path, str, str | None]]:
    """Yield ``(path, verdict, reason)`` for every entry under ``root``, depth first, in name order.

    ``verdict`` is ``"media"``, ``"error"`` (a broken or looping link, a link to a parent folder) or
    ``"ignored"``. Symbolic links to folders are followed unless they lead back to an ancestor.
    """

    def visit(folder: Path, ancestors: frozenset[tuple[int, int]]) -> Iterator[tuple[Path, str, str | None]]:
        try:
            entries = sorted(os.scandir(folder), key=lambda e: e.name)
        except OSError as err:
            yield folder, "error", f"cannot list folder ({err.strerror})"
            return
        for entry in entries:
            path = Path(entry.path)
            if entry.is_symlink():
                problem = _link_problem(path)
                if problem is not None:
                    yield path, "error", problem
                    continue
            try:
                is_dir = entry.is_dir()
                st = entry.stat() if is_dir else None
            except OSError as err:
                yield path, "error", f"cannot read ({err.strerror})"
                continue
            if is_dir:
                assert st is not None
                ident = (st.st_dev, st.st_ino)
                if ident in ancestors:
                    yield path, "error", "symbolic link to one of its parent folders (a loop), not followed"
                elif ident in exclude:
                    yield path, "ignored", "the output folder, not read as input"
                else:
                    yield from visit(path, ancestors | {ident})
            elif not entry.is_file():
                yield path, "ignored", "not a regular file"
            elif _media_kind(path) is None:
                yield path, "ignored", "neither an image nor a video"
            else:
                yield path, "media", None

    st = root.stat()
    yield from visit(root, frozenset({(st.st_dev, st.st_ino)}))


def scan_inputs(inputs: Sequence[str | os.PathLike], exclude: Sequence[str | os.PathLike] = ()) -> Scan:
    """Sort ``inputs`` into sources, errors and ignored entries (module docstring); folders in ``exclude``
    (e.g. the output folder) are not searched."""
    sources: list[Source] = []
    errors: list[str] = []
    ignored: list[str] = []
    used: set[str] = set()
    skip: set[tuple[int, int]] = set()
    for e in exclude:
        try:
            st = Path(e).stat()
            skip.add((st.st_dev, st.st_ino))
        except OSError:
            pass

    def add(kind: str, path: Path, name: str) -> None:
        unique, k = name, 2
        while unique in used:
            unique, k = f"{name}_{k}", k + 1
        used.add(unique)
        sources.append(Source(kind, path, unique))

    for item in inputs:
        path = Path(item)
        if path.is_symlink() and (problem := _link_problem(path)) is not None:
            errors.append(f"{path}: {problem}")
        elif path.is_dir():
            found = 0
            for p, verdict, reason in _walk(path, skip):
                if verdict == "media":
                    found += 1
                    add(_media_kind(p) or "image", p, p.relative_to(path).with_suffix("").as_posix())
                elif verdict == "error":
                    errors.append(f"{p}: {reason}")
                else:
                    ignored.append(f"{p}: {reason}")
            if not found:
                errors.append(f"{path}: folder holds no images ({', '.join(IMAGE_EXTS)}) or videos "
                              f"({', '.join(VIDEO_EXTS)})")
        elif not path.exists():
            errors.append(f"{path}: no such file or folder")
        elif not path.is_file():
            errors.append(f"{path}: not a regular file")
        elif (kind := _media_kind(path)) is not None:
            add(kind, path, path.stem)
        else:
            errors.append(f"{path}: not an image ({', '.join(IMAGE_EXTS)}) or video ({', '.join(VIDEO_EXTS)})")
    return Scan(sources, errors, ignored)


def collect_sources(inputs: Sequence[str | os.PathLike]) -> tuple[list[Source], list[str]]:
    """Images and videos, given or found recursively in folders; returns ``(sources, errors)``."""
    scan = scan_inputs(inputs)
    return scan.sources, scan.errors


def source_key(path: Path) -> dict[str, Any]:
    """What identifies a source file's content for resuming: resolved path, size, modification time (ns)."""
    st = path.stat()
    return {"path": str(path.resolve()), "size": int(st.st_size), "mtime_ns": int(st.st_mtime_ns)}


def frame_count(path: Path) -> int:
    """The number of frames a video container declares (0 when unknown or unreadable)."""
    cap = cv2.VideoCapture(str(path))
    try:
        return max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0) if cap.isOpened() else 0
    finally:
        cap.release()


@dataclass
class FrameItem:
    """One frame: its source, output name, index in the video (``None`` for an image), the decoded
    uint8 RGB ``[H,W,3]`` (``None`` when ``error`` or ``done``), an error message, and whether the caller's
    ``is_done`` said it need not be computed (then it was not decoded either)."""

    source: Source
    name: str
    index: int | None
    rgb: np.ndarray | None = None
    error: str | None = None
    done: bool = False


def iter_frame_items(sources: Sequence[Source],
                     is_done: Callable[[Source, str, int | None], bool] | None = None) -> Iterator[FrameItem]:
    """Every frame of ``sources`` in order; frames for which ``is_done(source, name, index)`` holds are
    yielded with ``done=True`` and not decoded (a video still has to be read through to reach later frames)."""
    for src in sources:
        if src.kind == "image":
            if is_done is not None and is_done(src, src.name, None):
                yield FrameItem(src, src.name, None, done=True)
                continue
            try:
                yield FrameItem(src, src.name, None, rgb=read_rgb(src.path))
            except DataError as err:
                yield FrameItem(src, src.name, None, error=str(err))
            continue
        cap = cv2.VideoCapture(str(src.path))
        if not cap.isOpened():
            yield FrameItem(src, src.name, None, error=f"{src.path}: cannot open video (not a video, or "
                                                       f"truncated)")
            continue
        try:  # the one pixel limit, from the container's header before any frame is decoded
            pixel_limit().check(int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
                                f"{src.path} (video)")
        except DataError as err:
            cap.release()
            yield FrameItem(src, src.name, None, error=str(err))
            continue
        index = 0
        try:
            while True:
                name = f"{src.name}_{index:06d}"
                if is_done is not None and is_done(src, name, index):
                    if not cap.grab():  # demux (and decode) without the colour conversion
                        break
                    yield FrameItem(src, name, index, done=True)
                    index += 1
                    continue
                ok, bgr = cap.read()
                if not ok:
                    break
                if bgr is None or bgr.ndim != 3 or bgr.shape[2] != 3:
                    yield FrameItem(src, name, index, error=f"{src.path}: frame {index} is not a colour frame")
                else:
                    yield FrameItem(src, name, index, rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
                index += 1
        finally:
            cap.release()
        if index == 0:
            yield FrameItem(src, src.name, None, error=f"{src.path}: no frame could be decoded")


#: (source, frame name, frame index or None, uint8 RGB or None, error or None)
Frame = tuple[Source, str, int | None, np.ndarray | None, str | None]


def iter_frames(sources: Sequence[Source]) -> Iterator[Frame]:
    """Yield ``(source, name, frame_index, rgb uint8 [H,W,3] or None, error or None)`` for every frame."""
    for f in iter_frame_items(sources):
        yield f.source, f.name, f.index, f.rgb, f.error
