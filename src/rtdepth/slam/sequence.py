"""The inputs of ``rtdepth slam``: an RGB-D sequence on disk or a video, as frames with intrinsics.

``open_sequence(path)`` recognises a TUM RGB-D folder (``rgb.txt``), a 7-Scenes folder
(``frame-NNNNNN.color.*``), the folder layout of ``rtdepth synth`` (``dataset.json``; one sequence, the
first unless ``sequence=`` names it), or a video file (``.mp4 .avi .mov .mkv .webm``, which needs
``intrinsics``). Frames can be resized (``size=(H, W)``, ``K`` scaled with them), strided and capped.

A frame whose files cannot be read is yielded with ``rgb=None`` and ``error`` set, so that the driver reports
it and carries on.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np

from ..data.io import pixel_limit

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v")


@dataclass
class SlamFrame:
    """One input frame: uint8 RGB ``[H,W,3]`` (``None`` if unreadable), sensor/GT depth in metres (``None``
    if the input has none), timestamp (s), ground-truth camera-to-world pose (or ``None``) and a name."""

    index: int
    timestamp: float
    rgb: np.ndarray | None
    depth: np.ndarray | None
    pose: np.ndarray | None
    name: str
    error: str | None = None


def scale_intrinsics(K: np.ndarray, src: tuple[int, int], dst: tuple[int, int]) -> np.ndarray:
    """``K`` of an image resized from ``src = (H, W)`` to ``dst`` (pixel-centre convention:
    ``c' = (c + ½)·s − ½``)."""
    sy, sx = dst[0] / src[0], dst[1] / src[1]
    K2 = np.array(K, dtype=np.float64, copy=True)
    K2[0, 0] *= sx
    K2[1, 1] *= sy
    K2[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    K2[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return K2


def parse_intrinsics(text: str | os.PathLike) -> np.ndarray:
    """``"fx,fy,cx,cy"`` or a text file holding a 3×3 matrix (or those four numbers) → ``K``."""
    path = Path(text)
    if path.is_file():
        values = np.loadtxt(path, dtype=np.float64).reshape(-1)
    else:
        try:
            values = np.array([float(v) for v in str(text).replace(" ", "").split(",")])
        except ValueError:
            raise ValueError(f"intrinsics must be 'fx,fy,cx,cy' or a file with a 3x3 matrix, got {text!r}") from None
    if values.size == 9:
        K = values.reshape(3, 3)
    elif values.size == 4:
        fx, fy, cx, cy = values
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    else:
        raise ValueError(f"intrinsics: expected 4 numbers (fx,fy,cx,cy) or 9 (3x3), got {values.size}")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"intrinsics: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    return K


class FrameSequence:
    """Frames of one sequence: ``K`` (at the output size), ``size`` (H, W), ``kind``, ``name``, ``has_depth``,
    ``len()`` and iteration over :class:`SlamFrame`."""

    def __init__(self, kind: str, name: str, K: np.ndarray, native: tuple[int, int], indices: list[int],
                 loader: Any, has_depth: bool, size: tuple[int, int] | None = None,
                 depth_range: tuple[float, float] = (0.1, 10.0)) -> None:
        self.kind, self.name = kind, name
        self.native = native
        self.size = tuple(size) if size is not None else native
        self.K = scale_intrinsics(K, native, self.size) if self.size != native else np.asarray(K, np.float64)
        self.indices = indices
        self._loader = loader
        self.has_depth = has_depth
        self.depth_range = depth_range
        self._undistort: Any = None
        self.distortion: list[float] | None = None

    def __len__(self) -> int:
        return len(self.indices)

    def set_distortion(self, coeffs: list[float] | None, K_native: np.ndarray) -> None:
        """Undistort every frame (OpenCV model ``k1 k2 p1 p2 k3``) onto the pinhole ``K_native`` before any
        resize (:class:`~rtdepth.data.readers.undistort.Undistorter`: colour bilinearly, depth with the nearest
        neighbour) — for inputs whose reader reports a distortion it has not removed."""
        from ..data.readers.undistort import Undistorter, has_distortion

        self._undistort = Undistorter(K_native, coeffs) if has_distortion(coeffs) else None
        self.distortion = list(coeffs) if self._undistort is not None else None

    def _resize(self, rgb: np.ndarray, depth: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
        if self._undistort is not None and rgb.shape[:2] == self.native:
            rgb, depth = self._undistort(rgb, depth)
        if rgb.shape[:2] == self.size:
            return rgb, depth
        H, W = self.size
        rgb = cv2.resize(rgb, (W, H), interpolation=cv2.INTER_AREA)
        if depth is not None:
            depth = cv2.resize(depth, (W, H), interpolation=cv2.INTER_NEAREST)
        return rgb, depth

    def __iter__(self) -> Iterator[SlamFrame]:
        for k, i in enumerate(self.indices):
            try:
                frame = self._loader(k, i)
            except (ValueError, OSError) as err:  # DataError is a ValueError
                yield SlamFrame(k, float(k), None, None, None, f"frame {i}", error=str(err))
                continue
            if frame.rgb is not None:
                frame.rgb, frame.depth = self._resize(frame.rgb, frame.depth)
            yield frame


def _dataset_frames(ds: Any, kind: str, name: str, indices: list[int], size, stride: int,
                    max_frames: int | None, undistort: bool = True, K_given: np.ndarray | None = None
                    ) -> FrameSequence:
    indices = indices[::stride]
    if max_frames is not None:
        indices = indices[:max_frames]
    if not indices:
        raise ValueError(f"{name}: no frames to process")
    first = ds[indices[0]]
    if first.get("K") is None and K_given is None:
        raise ValueError(f"{name}: the reader knows no intrinsics for this sequence (pass --intrinsics "
                         f"fx,fy,cx,cy)")
    K = K_given if K_given is not None else first["K"].numpy().astype(np.float64)
    native = tuple(first["image"].shape[1:])

    def load(k: int, i: int) -> SlamFrame:
        s = ds[i]
        rgb = (s["image"].permute(1, 2, 0).numpy() * 255.0 + 0.5).astype(np.uint8)
        depth = s["depth"][0].numpy().astype(np.float32)
        pose = s["pose"].numpy().astype(np.float64) if s.get("pose") is not None else None
        ts = float(s["meta"].get("timestamp", k))
        return SlamFrame(k, ts, rgb, depth, pose, s["meta"].get("name", str(i)))

    rng = (float(first["meta"].get("min_depth", 0.1)), float(first["meta"].get("max_depth", 10.0)))
    seq = FrameSequence(kind, name, K, native, indices, load, True, size, rng)
    if first["meta"].get("undistorted"):  # the reader removed the lens distortion
        seq.distortion = list(first["meta"].get("distortion") or [])
    elif undistort:
        seq.set_distortion(first["meta"].get("distortion"), K)
    return seq


def open_sequence(path: str | os.PathLike, *, kind: str | None = None, sequence: str | None = None,
                  intrinsics: str | np.ndarray | None = None, size: tuple[int, int] | None = None,
                  stride: int = 1, max_frames: int | None = None, undistort: bool = True) -> FrameSequence:
    """Open ``path`` (see the module docstring); ``kind`` forces ``tum``/``7scenes``/``folder``/``video``.
    Frames whose reader gives lens distortion (TUM fr1/fr2) are undistorted unless ``undistort=False``."""
    from ..data.readers import load_dataset

    path = Path(path)
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such sequence folder or video")
    if kind is None:
        kind = _detect(path)
    if kind == "video":
        return _video(path, intrinsics, size, stride, max_frames)
    if kind == "tum":
        ds = load_dataset("tum", str(path), split=sequence, undistort=undistort)
        indices = list(range(len(ds)))
    elif kind == "7scenes":
        ds = load_dataset("7scenes", str(path), split=sequence)
        indices = list(range(len(ds)))
    elif kind == "folder":
        ds = load_dataset("folder", str(path))
        seqs = ds.sequences()
        if not seqs:
            raise ValueError(f"{path}: the folder dataset has no sequences (meta/*.json with 'sequence')")
        chosen = sequence if sequence is not None else seqs[0]
        if chosen not in seqs:
            raise ValueError(f"{path}: no sequence {chosen!r}; it has {seqs}")
        indices = ds.frames_of(chosen)
        path = path / str(chosen)
    else:
        raise ValueError(f"unknown sequence kind {kind!r}; choose tum, 7scenes, folder or video")
    K_given = None
    if intrinsics is not None:  # given at the frames' native size; they replace (or supply) the reader's
        K_given = parse_intrinsics(intrinsics) if not isinstance(intrinsics, np.ndarray) else intrinsics
    seq = _dataset_frames(ds, kind, str(path), indices, size, stride, max_frames, undistort, K_given)
    if K_given is not None:
        seq.K = scale_intrinsics(K_given, seq.native, seq.size)
    return seq


def _detect(path: Path) -> str:
    if path.is_file():
        if path.suffix.lower() in VIDEO_SUFFIXES:
            return "video"
        raise ValueError(f"{path}: not a video ({', '.join(VIDEO_SUFFIXES)}) nor a sequence folder")
    if (path / "rgb.txt").is_file():
        return "tum"
    if (path / "dataset.json").is_file():
        return "folder"
    for d in (path, *sorted(p for p in path.iterdir() if p.is_dir())):
        if any(p.name.startswith("frame-") and ".color." in p.name for p in d.iterdir()):
            return "7scenes"
    raise ValueError(f"{path}: not a TUM folder (rgb.txt), a 7-Scenes folder (frame-*.color.*), an rtdepth "
                     f"folder dataset (dataset.json) nor a video")


def _video(path: Path, intrinsics, size, stride: int, max_frames: int | None) -> FrameSequence:
    if intrinsics is None:
        raise ValueError(f"{path}: a video needs intrinsics ('fx,fy,cx,cy' or a 3x3 matrix file)")
    K = parse_intrinsics(intrinsics) if not isinstance(intrinsics, np.ndarray) else np.asarray(intrinsics)
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ValueError(f"{path}: OpenCV cannot open this video")
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    try:  # the one pixel limit of every reader, from the container's frame size before any frame is decoded
        pixel_limit().check(int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), path)
    except ValueError:
        cap.release()
        raise
    ok, first = cap.read()
    cap.release()
    if not ok:
        raise ValueError(f"{path}: the video has no readable frame")
    native = first.shape[:2]
    indices = list(range(max(n, 1)))[::stride]
    if max_frames is not None:
        indices = indices[:max_frames]
    state: dict[str, Any] = {"cap": None, "pos": 0}

    def load(k: int, i: int) -> SlamFrame:
        if state["cap"] is None:
            state["cap"] = cv2.VideoCapture(str(path))
        cap = state["cap"]
        while state["pos"] < i:
            cap.grab()
            state["pos"] += 1
        ok, bgr = cap.read()
        state["pos"] += 1
        if not ok:
            raise ValueError(f"{path}: frame {i} could not be decoded")
        return SlamFrame(k, i / fps, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), None, None, f"frame{i:06d}")

    return FrameSequence("video", str(path), K, native, indices, load, False, size)
