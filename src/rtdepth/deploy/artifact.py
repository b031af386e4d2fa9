"""Deployment artifacts: what ``export``/``compress`` write and what :func:`rtdepth.deploy.load_runtime` reads.

Four layouts are artifacts:

* an ONNX file ``NAME.onnx`` (fp32, fp16 or INT8 QDQ), optionally with a sidecar ``NAME.onnx.json``;
* an OpenVINO IR ``NAME.xml`` + ``NAME.bin`` (fp32, or INT8 from NNCF), optionally with ``NAME.xml.json``;
* a folder artifact ``DIR/`` with ``DIR/artifact.json`` and either ``DIR/model.onnx`` (``"format": "onnx"``),
  ``DIR/model.xml`` + ``DIR/model.bin`` (``"format": "openvino"``) or a PyTorch model folder ``DIR/model/``
  (``config.json`` + ``model.safetensors``, ``"format": "torch"``);
* a plain PyTorch model folder (``config.json`` + ``model.safetensors``) as written by ``save_pretrained``.

``precision`` is what the artifact computes in: ``fp32``, ``fp16``, ``int8`` (stored so) or ``bf16`` (an fp32
graph that its runtime is asked to run in bfloat16, e.g. OpenVINO's ``INFERENCE_PRECISION_HINT``).
:func:`read_artifact` is the one step that turns a path into an :class:`ArtifactInfo`; the backends
(:mod:`rtdepth.deploy.backends`) build a runtime from that, never from the path again.

The metadata (``artifact.json`` or the sidecar) is one JSON object::

    {"scheme": "int8", "source_model": "runs/speed/model", "calibration": "folder:data/val",
     "format": "onnx", "file": "model.onnx", "input_size": [192, 256], "min_depth": 0.1,
     "max_depth": 10.0, "output_kind": "metric", "precision": "int8"}

``file`` is relative to the folder holding the metadata. Extra keys are kept (``ArtifactInfo.extra``).
An ONNX file exported by rtdepth also carries ``input_size``/``min_depth``/``max_depth``/``output_kind``/
``source_model`` in its ``metadata_props`` (keys ``rtdepth.*``), so a bare ``.onnx`` reads the same way.
"""

from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..models.base import CONFIG_NAME, WEIGHTS_NAME, read_model_config
from ..utils import write_json_atomic

ARTIFACT_NAME = "artifact.json"
SIDECAR_SUFFIX = ".json"  # appended to the ONNX file name: model.onnx -> model.onnx.json
ONNX_META_PREFIX = "rtdepth."
FORMATS = ("onnx", "openvino", "torch")
PRECISIONS = ("fp32", "fp16", "bf16", "int8")
OUTPUT_KINDS = ("metric", "relative_inverse")
DEFAULT_FILES = {"onnx": "model.onnx", "openvino": "model.xml", "torch": "model"}
FILE_SUFFIXES = {".onnx": "onnx", ".xml": "openvino"}
_KNOWN_KEYS = ("scheme", "source_model", "calibration", "format", "file", "input_size", "min_depth",
               "max_depth", "output_kind", "precision")


class ArtifactError(ValueError):
    """An artifact (file, folder or its metadata) is missing or malformed; the message names which."""


@dataclass
class ArtifactInfo:
    """What an artifact is and where its loadable file lies.

    ``path`` is what the user gave; ``file`` the ONNX file or PyTorch model folder actually loaded;
    ``meta_path`` the JSON it was described by (``None`` for a bare ONNX file or a plain model folder).
    Fields a layout cannot tell (``input_size`` of a plain model folder) are ``None`` until loaded.
    """

    path: Path
    format: str
    file: Path
    precision: str = "fp32"
    scheme: str | None = None
    source_model: str | None = None
    calibration: Any = None
    input_size: tuple[int, int] | None = None
    min_depth: float | None = None
    max_depth: float | None = None
    output_kind: str = "metric"
    meta_path: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def files(self) -> list[Path]:
        """The files on disk that loading this artifact reads (the ONNX file and any external-data files
        beside it, or the model folder's config and weights) — what "size on disk" counts."""
        if self.format == "torch":
            return [p for p in (self.file / CONFIG_NAME, self.file / WEIGHTS_NAME) if p.is_file()]
        if self.format == "openvino":
            return [p for p in (self.file, self.file.with_suffix(".bin")) if p.is_file()]
        out = [self.file]
        out.extend(_onnx_external_files(self.file))
        return out

    @property
    def size_bytes(self) -> int:
        """Bytes on disk of :meth:`files`."""
        return sum(p.stat().st_size for p in self.files())

    def to_dict(self) -> dict[str, Any]:
        """The metadata as written to ``artifact.json`` (``file`` relative to the metadata's folder)."""
        base = self.meta_path.parent if self.meta_path is not None else self.file.parent
        try:
            rel = os.path.relpath(self.file, base)
        except ValueError:  # different drives
            rel = str(self.file)
        d: dict[str, Any] = {
            "scheme": self.scheme, "source_model": self.source_model, "calibration": self.calibration,
            "format": self.format, "file": rel,
            "input_size": list(self.input_size) if self.input_size is not None else None,
            "min_depth": self.min_depth, "max_depth": self.max_depth, "output_kind": self.output_kind,
            "precision": self.precision,
        }
        d.update(self.extra)
        return d


# --- writing --------------------------------------------------------------------------------------------
def _check_fields(where: str, fmt: Any, precision: Any, input_size: Any, min_depth: Any, max_depth: Any,
                  output_kind: Any) -> tuple[str, str, tuple[int, int] | None, float | None, float | None, str]:
    if fmt not in FORMATS:
        raise ArtifactError(f"{where}: 'format' must be one of {list(FORMATS)}, got {fmt!r}")
    if precision not in PRECISIONS:
        raise ArtifactError(f"{where}: 'precision' must be one of {list(PRECISIONS)}, got {precision!r}")
    if output_kind not in OUTPUT_KINDS:
        raise ArtifactError(f"{where}: 'output_kind' must be one of {list(OUTPUT_KINDS)}, got {output_kind!r}")
    size = None
    if input_size is not None:
        if (not isinstance(input_size, (list, tuple)) or len(input_size) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in input_size)):
            raise ArtifactError(f"{where}: 'input_size' must be [H, W] with positive integers, got {input_size!r}")
        size = (int(input_size[0]), int(input_size[1]))
    lo = hi = None
    if min_depth is not None or max_depth is not None:
        try:
            lo, hi = float(min_depth), float(max_depth)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ArtifactError(f"{where}: 'min_depth' and 'max_depth' must both be numbers, got "
                                f"{min_depth!r} and {max_depth!r}") from None
        if not 0 < lo < hi:
            raise ArtifactError(f"{where}: need 0 < min_depth < max_depth, got {lo} and {hi}")
    return fmt, precision, size, lo, hi, output_kind


def _metadata(*, scheme: str | None, source_model: Any, calibration: Any, fmt: str, file: str,
              input_size: tuple[int, int] | None, min_depth: float | None, max_depth: float | None,
              output_kind: str, precision: str, extra: Mapping[str, Any] | None) -> dict[str, Any]:
    meta: dict[str, Any] = {
        "scheme": scheme, "source_model": None if source_model is None else str(source_model),
        "calibration": calibration, "format": fmt, "file": file,
        "input_size": list(input_size) if input_size is not None else None,
        "min_depth": min_depth, "max_depth": max_depth, "output_kind": output_kind, "precision": precision,
    }
    for k, v in (extra or {}).items():
        if k in meta:
            raise ArtifactError(f"extra key {k!r} collides with a standard artifact field")
        meta[k] = v
    try:
        json.dumps(meta)
    except TypeError as err:
        raise ArtifactError(f"artifact metadata must be JSON-serialisable ({err})") from err
    return meta


def _model_fields(model: Any) -> dict[str, Any]:
    return {"input_size": tuple(model.input_size), "min_depth": float(model.min_depth),
            "max_depth": float(model.max_depth), "output_kind": getattr(model, "output_kind", "metric")}


def write_artifact(
    directory: str | os.PathLike,
    *,
    format: str,
    scheme: str | None = None,
    precision: str = "fp32",
    file: str | None = None,
    source_model: str | os.PathLike | None = None,
    calibration: Any = None,
    input_size: tuple[int, int] | None = None,
    min_depth: float | None = None,
    max_depth: float | None = None,
    output_kind: str | None = None,
    model: Any = None,
    extra: Mapping[str, Any] | None = None,
) -> ArtifactInfo:
    """Write ``directory/artifact.json`` describing the model already written into ``directory``.

    ``file`` (relative to ``directory``) defaults to ``model.onnx`` for ``format="onnx"`` and ``model`` (a
    PyTorch model folder) for ``format="torch"``; it must exist — write the model first. ``input_size``,
    ``min_depth``, ``max_depth`` and ``output_kind`` default to those of ``model`` (a ``DepthModel``) when
    given. ``calibration`` is any JSON value (e.g. ``"folder:data/val"`` or ``{"data": ..., "samples": 64}``).
    Returns the :class:`ArtifactInfo` read back from disk.
    """
    directory = Path(directory)
    fields = _model_fields(model) if model is not None else {}
    input_size = input_size if input_size is not None else fields.get("input_size")
    min_depth = min_depth if min_depth is not None else fields.get("min_depth")
    max_depth = max_depth if max_depth is not None else fields.get("max_depth")
    output_kind = output_kind or fields.get("output_kind", "metric")
    where = str(directory / ARTIFACT_NAME)
    if input_size is not None:
        input_size = tuple(int(v) for v in input_size)  # type: ignore[assignment]
    fmt, precision, size, lo, hi, kind = _check_fields(where, format, precision, input_size, min_depth,
                                                       max_depth, output_kind)
    file = file if file is not None else DEFAULT_FILES[fmt]
    target = directory / file
    _check_target(where, fmt, target)
    meta = _metadata(scheme=scheme, source_model=source_model, calibration=calibration, fmt=fmt, file=file,
                     input_size=size, min_depth=lo, max_depth=hi, output_kind=kind, precision=precision,
                     extra=extra)
    write_json_atomic(directory / ARTIFACT_NAME, meta)
    return read_artifact(directory)


def write_sidecar(
    model_path: str | os.PathLike,
    *,
    scheme: str | None = None,
    precision: str = "fp32",
    source_model: str | os.PathLike | None = None,
    calibration: Any = None,
    input_size: tuple[int, int] | None = None,
    min_depth: float | None = None,
    max_depth: float | None = None,
    output_kind: str | None = None,
    model: Any = None,
    extra: Mapping[str, Any] | None = None,
) -> ArtifactInfo:
    """Write ``NAME.onnx.json`` (``NAME.xml.json``) beside the existing ONNX file (OpenVINO IR) ``model_path``
    (fields as :func:`write_artifact`)."""
    onnx_path = Path(model_path)
    fmt_of_file = FILE_SUFFIXES.get(onnx_path.suffix.lower())
    if fmt_of_file is None:
        raise ArtifactError(f"{onnx_path}: a sidecar describes an .onnx or an OpenVINO .xml file")
    fields = _model_fields(model) if model is not None else {}
    input_size = input_size if input_size is not None else fields.get("input_size")
    min_depth = min_depth if min_depth is not None else fields.get("min_depth")
    max_depth = max_depth if max_depth is not None else fields.get("max_depth")
    output_kind = output_kind or fields.get("output_kind", "metric")
    side = sidecar_path(onnx_path)
    if input_size is not None:
        input_size = tuple(int(v) for v in input_size)  # type: ignore[assignment]
    fmt, precision, size, lo, hi, kind = _check_fields(str(side), fmt_of_file, precision, input_size, min_depth,
                                                       max_depth, output_kind)
    _check_target(str(side), fmt, onnx_path)
    meta = _metadata(scheme=scheme, source_model=source_model, calibration=calibration, fmt=fmt,
                     file=onnx_path.name, input_size=size, min_depth=lo, max_depth=hi, output_kind=kind,
                     precision=precision, extra=extra)
    write_json_atomic(side, meta)
    return read_artifact(onnx_path)


def sidecar_path(onnx_path: str | os.PathLike) -> Path:
    """``model.onnx`` → ``model.onnx.json`` (``model.xml`` → ``model.xml.json``)."""
    p = Path(onnx_path)
    return p.with_name(p.name + SIDECAR_SUFFIX)


def _check_target(where: str, fmt: str, target: Path) -> None:
    if fmt == "onnx":
        if not target.is_file():
            raise ArtifactError(f"{where}: ONNX file {target} does not exist (write the model before its metadata)")
    elif fmt == "openvino":
        if not target.is_file() or not target.with_suffix(".bin").is_file():
            raise ArtifactError(f"{where}: OpenVINO IR {target} (+ {target.with_suffix('.bin').name}) does not "
                                f"exist (write the model before its metadata)")
    else:
        if not (target / CONFIG_NAME).is_file() or not (target / WEIGHTS_NAME).is_file():
            raise ArtifactError(f"{where}: {target} is not a PyTorch model folder (needs {CONFIG_NAME} and "
                                f"{WEIGHTS_NAME}; write the model with save_pretrained first)")


# --- reading --------------------------------------------------------------------------------------------
def read_artifact(path: str | os.PathLike) -> ArtifactInfo:
    """Describe the artifact at ``path``: an ONNX file (with or without sidecar), a folder artifact
    (``artifact.json``), the metadata JSON itself, or a plain PyTorch model folder.

    Raises :class:`ArtifactError` (a ``ValueError``) or ``FileNotFoundError`` naming what is wrong.
    """
    path = Path(os.fspath(path))
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such artifact (an .onnx file, an artifact folder with "
                                f"{ARTIFACT_NAME}, or a model folder with {CONFIG_NAME})")
    if path.is_dir():
        if (path / ARTIFACT_NAME).is_file():
            return _read_meta(path, path / ARTIFACT_NAME)
        if (path / CONFIG_NAME).is_file():
            return _read_torch_folder(path)
        raise ArtifactError(f"{path}: a folder with neither {ARTIFACT_NAME} nor {CONFIG_NAME}; not an artifact")
    if path.suffix.lower() in FILE_SUFFIXES:
        if path.stat().st_size == 0:
            raise ArtifactError(f"{path}: the file is empty (0 bytes), not a model")
        side = sidecar_path(path)
        if side.is_file():
            info = _read_meta(path, side)
            if info.file.resolve() != path.resolve():
                raise ArtifactError(f"{side}: 'file' names {info.file}, not the model file {path} beside it")
            return info
        return _read_bare_onnx(path) if path.suffix.lower() == ".onnx" else _read_bare_ir(path)
    if path.suffix.lower() == ".json":
        return _read_meta(path, path)
    raise ArtifactError(f"{path}: not an artifact (expected an .onnx file, an OpenVINO .xml, an artifact folder, "
                        f"a model folder, or artifact metadata .json)")


def _read_meta(given: Path, meta_path: Path) -> ArtifactInfo:
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as err:
        raise ArtifactError(f"{meta_path}: not valid JSON ({err})") from err
    if not isinstance(meta, dict):
        raise ArtifactError(f"{meta_path}: artifact metadata must be a JSON object, got {type(meta).__name__}")
    fmt = meta.get("format")
    if fmt is None:
        raise ArtifactError(f"{meta_path}: missing 'format' ({' or '.join(FORMATS)})")
    fmt, precision, size, lo, hi, kind = _check_fields(
        str(meta_path), fmt, meta.get("precision", "fp32"), meta.get("input_size"), meta.get("min_depth"),
        meta.get("max_depth"), meta.get("output_kind", "metric"))
    file = meta.get("file") or DEFAULT_FILES[fmt]
    if not isinstance(file, str):
        raise ArtifactError(f"{meta_path}: 'file' must be a path string, got {file!r}")
    target = (meta_path.parent / file)
    _check_target(str(meta_path), fmt, target)
    scheme = meta.get("scheme")
    if scheme is not None and not isinstance(scheme, str):
        raise ArtifactError(f"{meta_path}: 'scheme' must be a string or null, got {scheme!r}")
    source = meta.get("source_model")
    return ArtifactInfo(
        path=given, format=fmt, file=target, precision=precision, scheme=scheme,
        source_model=None if source is None else str(source), calibration=meta.get("calibration"),
        input_size=size, min_depth=lo, max_depth=hi, output_kind=kind, meta_path=meta_path,
        extra={k: v for k, v in meta.items() if k not in _KNOWN_KEYS},
    )


def _read_torch_folder(path: Path) -> ArtifactInfo:
    cfg = read_model_config(path)
    if not (path / WEIGHTS_NAME).is_file():
        raise FileNotFoundError(f"{path / WEIGHTS_NAME}: missing weights file")
    precision = safetensors_precision(path / WEIGHTS_NAME)
    return ArtifactInfo(path=path, format="torch", file=path, precision=precision,
                        extra={"model_name": str(cfg["rtdepth_model"])})


def safetensors_precision(weights: Path) -> str:
    """``"fp16"`` if the floating-point tensors of a safetensors file are half precision, else ``"fp32"``
    (read from the file's JSON header only: 8-byte little-endian length, then the header)."""
    try:
        with open(weights, "rb") as fh:
            (n,) = struct.unpack("<Q", fh.read(8))
            header = json.loads(fh.read(n))
    except (OSError, struct.error, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ArtifactError(f"{weights}: not a readable safetensors file ({err})") from err
    dtypes = {v.get("dtype") for k, v in header.items() if k != "__metadata__" and isinstance(v, dict)}
    floats = dtypes & {"F16", "BF16", "F32", "F64"}
    return "fp16" if floats and floats <= {"F16"} else "fp32"


def _read_bare_onnx(path: Path) -> ArtifactInfo:
    """An ONNX file without sidecar: fields from its ``rtdepth.*`` metadata_props and its input shape."""
    try:
        import onnx
    except ImportError as err:  # pragma: no cover - onnx is in the [onnx] extra
        raise ImportError("reading an ONNX artifact needs the 'onnx' package (pip install rtdepth[onnx])") from err
    try:
        proto = onnx.load(str(path), load_external_data=False)
    except Exception as err:  # onnx raises DecodeError and friends
        raise ArtifactError(f"{path}: not a readable ONNX model ({err})") from err
    if not proto.graph.node or not proto.graph.input:
        raise ArtifactError(f"{path}: not an ONNX model (the file parses to an empty graph)")
    props = {p.key[len(ONNX_META_PREFIX):]: p.value for p in proto.metadata_props
             if p.key.startswith(ONNX_META_PREFIX)}
    size = None
    if "input_size" in props:
        size = json.loads(props["input_size"])
    elif proto.graph.input:
        dims = proto.graph.input[0].type.tensor_type.shape.dim
        if len(dims) == 4 and all(d.HasField("dim_value") for d in dims[2:]):
            size = [int(dims[2].dim_value), int(dims[3].dim_value)]
    return _info_from_props(path, "onnx", props, size, props.get("precision") or onnx_precision(proto))


def _info_from_props(path: Path, fmt: str, props: dict[str, str], size: Any, precision: str) -> ArtifactInfo:
    """The :class:`ArtifactInfo` of a single-file artifact from its ``rtdepth.*`` metadata (ONNX
    ``metadata_props`` or IR ``rt_info``); keys it does not know are kept in ``extra``."""
    _, precision, size_t, lo, hi, kind = _check_fields(
        str(path), fmt, precision, size,
        float(props["min_depth"]) if "min_depth" in props else None,
        float(props["max_depth"]) if "max_depth" in props else None,
        props.get("output_kind", "metric"))
    known = {"input_size", "min_depth", "max_depth", "output_kind", "precision", "scheme", "source_model"}
    return ArtifactInfo(path=path, format=fmt, file=path, precision=precision,
                        scheme=props.get("scheme"), source_model=props.get("source_model"),
                        input_size=size_t, min_depth=lo, max_depth=hi, output_kind=kind,
                        extra={k: v for k, v in props.items() if k not in known})


def read_ir_metadata(path: Path) -> tuple[dict[str, str], list[int] | None, set[str]]:
    """``(rtdepth.* rt_info, the first Parameter's shape, the layer types)`` of an OpenVINO IR ``.xml``, read
    with the standard library (no openvino import): the IR is XML with ``<layers>`` and ``<rt_info>``."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as err:
        raise ArtifactError(f"{path}: not a readable OpenVINO IR ({err})") from err
    if root.tag != "net" or root.find("layers") is None:
        raise ArtifactError(f"{path}: not an OpenVINO IR (no <net><layers>)")
    layers = root.find("layers")
    types = {layer.get("type", "") for layer in layers}
    shape = None
    for layer in layers:
        if layer.get("type") == "Parameter":
            data = layer.find("data")
            text = data.get("shape", "") if data is not None else ""
            try:
                shape = [int(v) for v in text.split(",")] if text else None
            except ValueError:  # dynamic dimensions ("?", "1..8")
                shape = None
            break
    props: dict[str, str] = {}
    rt = root.find("rt_info")
    if rt is not None:
        framework = rt.find("framework")  # ONNX metadata_props carried over by the converter
        for el in (framework if framework is not None else []):
            if el.tag.startswith(ONNX_META_PREFIX) and el.get("value") is not None:
                props[el.tag[len(ONNX_META_PREFIX):]] = el.get("value")
        ours = rt.find("rtdepth")
        for el in (ours if ours is not None else []):
            if el.get("value") is not None:
                props[el.tag] = el.get("value")
    return props, shape, types


def _read_bare_ir(path: Path) -> ArtifactInfo:
    """An OpenVINO IR without sidecar: fields from its ``rtdepth`` rt_info and its input shape."""
    if not path.with_suffix(".bin").is_file():
        raise ArtifactError(f"{path}: the IR's weights {path.with_suffix('.bin').name} are missing beside it")
    props, shape, types = read_ir_metadata(path)
    size = json.loads(props["input_size"]) if "input_size" in props else (
        shape[2:] if shape is not None and len(shape) == 4 else None)
    # an NNCF-quantized IR keeps the ONNX export's "precision: fp32" in its framework rt_info: the graph decides
    precision = "int8" if "FakeQuantize" in types else (props.get("precision") or "fp32")
    return _info_from_props(path, "openvino", props, size, precision)


def onnx_precision(proto: Any) -> str:
    """Guess the precision of an ONNX graph: ``int8`` if it has QuantizeLinear/QLinear*/ConvInteger nodes,
    ``fp16`` if its float initializers are float16, else ``fp32``."""
    from onnx import TensorProto

    ops = {n.op_type for n in proto.graph.node}
    if ops & {"QuantizeLinear", "DequantizeLinear", "QLinearConv", "QLinearMatMul", "ConvInteger",
              "MatMulInteger", "DynamicQuantizeLinear"}:
        return "int8"
    kinds = {t.data_type for t in proto.graph.initializer}
    if TensorProto.FLOAT16 in kinds and TensorProto.FLOAT not in kinds:
        return "fp16"
    return "fp32"


def _onnx_external_files(path: Path) -> list[Path]:
    """External-data files an ONNX model references (read from the proto without loading the data)."""
    try:
        import onnx
        from onnx.external_data_helper import _get_all_tensors, uses_external_data
    except ImportError:
        return []
    try:
        proto = onnx.load(str(path), load_external_data=False)
    except Exception:
        return []
    out: list[Path] = []
    for t in _get_all_tensors(proto):
        if uses_external_data(t):
            loc = next((e.value for e in t.external_data if e.key == "location"), None)
            if loc:
                p = path.parent / loc
                if p.is_file() and p not in out:
                    out.append(p)
    return out


def onnx_metadata(model: Any, *, source_model: str | None = None, precision: str = "fp32",
                  scheme: str | None = None) -> dict[str, str]:
    """The ``rtdepth.*`` metadata_props stored in an exported ONNX file (string values)."""
    props = {
        "input_size": json.dumps(list(model.input_size)),
        "min_depth": repr(float(model.min_depth)),
        "max_depth": repr(float(model.max_depth)),
        "output_kind": getattr(model, "output_kind", "metric"),
        "precision": precision,
        "model_name": getattr(model, "model_name", type(model).__name__),
    }
    if getattr(model, "canonical_focal", None) is not None:  # the graph outputs canonical-camera depth
        props["canonical_focal"] = repr(float(model.canonical_focal))
    if source_model is not None:
        props["source_model"] = str(source_model)
    if scheme is not None:
        props["scheme"] = scheme
    return {ONNX_META_PREFIX + k: v for k, v in props.items()}
