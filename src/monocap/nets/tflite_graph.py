"""Read a TFLite flatbuffer into plain dataclasses (first subgraph only).

The `tflite` package gives generated flatbuffer accessors; this module turns them into a
small, immutable description the converter can walk: tensors (with their constant contents
decoded to numpy, sparse ones left in their compressed form), operators (with their builtin
options as a ``{field: value}`` dict) and the graph's inputs and outputs. Nothing here knows
about ONNX.
"""

from __future__ import annotations

import importlib
import struct
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from monocap.errors import BadModelFile

# TFLite TensorType enum value -> numpy dtype (only the types a float model can carry).
TENSOR_DTYPES: dict[int, np.dtype] = {
    0: np.dtype(np.float32),
    1: np.dtype(np.float16),
    2: np.dtype(np.int32),
    3: np.dtype(np.uint8),
    4: np.dtype(np.int64),
    6: np.dtype(np.bool_),
    7: np.dtype(np.int16),
    9: np.dtype(np.int8),
    10: np.dtype(np.float64),
}


@dataclass(frozen=True)
class Quantization:
    """Affine quantisation ``real = scale * (q - zero_point)`` along ``axis`` (per channel)."""

    scale: np.ndarray  # (C,) or (1,) float32
    zero_point: np.ndarray  # (C,) or (1,) int64
    axis: int


@dataclass(frozen=True)
class DimMeta:
    """One level of a sparse tensor's traversal: dense with a size, or CSR segments/indices."""

    dense: bool
    dense_size: int
    segments: np.ndarray  # (n+1,) int64, empty when dense
    indices: np.ndarray  # (nnz,) int64, empty when dense


@dataclass(frozen=True)
class Sparsity:
    """TFLite sparsity parameters: a traversal order over the (blocked) dims and their levels."""

    traversal_order: tuple[int, ...]
    block_map: tuple[int, ...]
    dims: tuple[DimMeta, ...]


@dataclass(frozen=True)
class TfTensor:
    """One tensor. ``data`` holds constant contents: shaped for dense, 1-D values for sparse."""

    index: int
    name: str
    shape: tuple[int, ...]
    dtype: np.dtype
    data: np.ndarray | None
    quant: Quantization | None
    sparsity: Sparsity | None


@dataclass(frozen=True)
class TfOp:
    """One operator: ``kind`` is the builtin name (``CONV_2D``) or ``CUSTOM:<code>``."""

    index: int
    kind: str
    inputs: tuple[int, ...]  # -1 marks an omitted optional input
    outputs: tuple[int, ...]
    options: dict[str, Any]
    custom_options: bytes


@dataclass(frozen=True)
class TfGraph:
    """The first subgraph of a TFLite model."""

    tensors: tuple[TfTensor, ...]
    ops: tuple[TfOp, ...]
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    version: int
    description: str


@cache
def builtin_names() -> dict[int, str]:
    """BuiltinOperator enum value -> name, e.g. ``3 -> "CONV_2D"``."""
    import tflite

    enum = tflite.BuiltinOperator
    return {v: k for k, v in vars(enum).items() if not k.startswith("_") and isinstance(v, int)}


@cache
def options_names() -> dict[int, str]:
    """BuiltinOptions union tag -> options table name, e.g. ``1 -> "Conv2DOptions"``."""
    import tflite

    enum = tflite.BuiltinOptions
    return {v: k for k, v in vars(enum).items() if not k.startswith("_") and isinstance(v, int)}


@cache
def options_fields(table: str) -> tuple[str, ...]:
    """Field names of an options table, read off its generated ``<Table>Add<Field>`` helpers."""
    module = importlib.import_module(f"tflite.{table}")
    prefix = f"{table}Add"
    return tuple(n[len(prefix) :] for n in dir(module) if n.startswith(prefix))


def _read_options(op: Any) -> dict[str, Any]:
    tag = op.BuiltinOptionsType()
    if tag == 0:
        return {}
    table = options_names()[tag]
    module = importlib.import_module(f"tflite.{table}")
    holder = op.BuiltinOptions()
    obj = getattr(module, table)()
    obj.Init(holder.Bytes, holder.Pos)
    out: dict[str, Any] = {}
    for field in options_fields(table):
        if hasattr(obj, f"{field}AsNumpy"):
            raw = getattr(obj, f"{field}AsNumpy")()
            out[field] = tuple(int(v) for v in np.atleast_1d(raw)) if not np.isscalar(raw) else ()
        else:
            out[field] = getattr(obj, field)()
    return out


def _index_vector(meta: Any, kind: str) -> np.ndarray:
    # Segments and indices are a union of int32/uint16/uint8 vectors.
    import tflite

    tag = getattr(meta, f"Array{kind}Type")()
    if tag == 0:
        return np.zeros(0, np.int64)
    cls = {1: tflite.Int32Vector, 2: tflite.Uint16Vector, 3: tflite.Uint8Vector}[tag]
    holder = getattr(meta, f"Array{kind}")()
    vec = cls()
    vec.Init(holder.Bytes, holder.Pos)
    values = vec.ValuesAsNumpy()
    return np.zeros(0, np.int64) if np.isscalar(values) else values.astype(np.int64)


def _read_sparsity(sp: Any) -> Sparsity:
    dims = []
    for j in range(sp.DimMetadataLength()):
        meta = sp.DimMetadata(j)
        dense = meta.Format() == 0
        dims.append(
            DimMeta(
                dense=dense,
                dense_size=int(meta.DenseSize()),
                segments=np.zeros(0, np.int64) if dense else _index_vector(meta, "Segments"),
                indices=np.zeros(0, np.int64) if dense else _index_vector(meta, "Indices"),
            )
        )
    block_map = sp.BlockMapAsNumpy() if sp.BlockMapLength() else np.zeros(0, np.int64)
    return Sparsity(
        traversal_order=tuple(int(v) for v in sp.TraversalOrderAsNumpy()),
        block_map=tuple(int(v) for v in block_map),
        dims=tuple(dims),
    )


def _read_quant(q: Any) -> Quantization | None:
    if q is None or q.ScaleLength() == 0:
        return None
    zp = q.ZeroPointAsNumpy() if q.ZeroPointLength() else np.zeros(q.ScaleLength(), np.int64)
    return Quantization(
        scale=q.ScaleAsNumpy().astype(np.float32),
        zero_point=np.asarray(zp, np.int64),
        axis=int(q.QuantizedDimension()),
    )


def _buffer_bytes(model: Any, data: bytes, index: int) -> bytes:
    buf = model.Buffers(index)
    if buf is None:
        return b""
    # Models over 2 GB keep buffers after the flatbuffer, addressed by offset and size.
    if buf.Offset() > 1:
        return data[buf.Offset() : buf.Offset() + buf.Size()]
    if buf.DataLength() == 0:
        return b""
    return buf.DataAsNumpy().tobytes()


def _read_tensor(model: Any, data: bytes, sub: Any, i: int, name: str) -> TfTensor:
    t = sub.Tensors(i)
    if t.Type() not in TENSOR_DTYPES:
        raise BadModelFile(f"{name}: tensor {t.Name()!r} has unsupported type {t.Type()}")
    dtype = TENSOR_DTYPES[t.Type()]
    shape = tuple(int(v) for v in t.ShapeAsNumpy()) if t.ShapeLength() else ()
    sparsity = _read_sparsity(t.Sparsity()) if t.Sparsity() is not None else None
    raw = _buffer_bytes(model, data, t.Buffer())
    values = None
    if raw:
        values = np.frombuffer(raw, dtype=dtype).copy()
        if sparsity is None:
            if values.size != int(np.prod(shape, dtype=np.int64)):
                raise BadModelFile(f"{name}: tensor {t.Name()!r} buffer does not match its shape")
            values = values.reshape(shape)
    return TfTensor(
        index=i,
        name=t.Name().decode("utf-8", "replace") if t.Name() else f"t{i}",
        shape=shape,
        dtype=dtype,
        data=values,
        quant=_read_quant(t.Quantization()),
        sparsity=sparsity,
    )


def read_tflite(data: bytes, name: str = "model") -> TfGraph:
    """Parse TFLite flatbuffer bytes into a :class:`TfGraph`; BadModelFile if it is not one."""
    import tflite

    if len(data) < 8 or data[4:8] != b"TFL3":
        raise BadModelFile(f"{name}: not a TFLite flatbuffer (no TFL3 identifier)")
    try:
        model = tflite.Model.GetRootAsModel(data, 0)
        if model.SubgraphsLength() < 1:
            raise BadModelFile(f"{name}: TFLite model has no subgraph")
        sub = model.Subgraphs(0)
        tensors = tuple(_read_tensor(model, data, sub, i, name) for i in range(sub.TensorsLength()))
        names = builtin_names()
        ops = []
        for i in range(sub.OperatorsLength()):
            op = sub.Operators(i)
            code = model.OperatorCodes(op.OpcodeIndex())
            # Codes above 127 live only in BuiltinCode; older files only fill the deprecated one.
            builtin = max(int(code.BuiltinCode()), int(code.DeprecatedBuiltinCode()))
            kind = names.get(builtin, f"UNKNOWN_{builtin}")
            if kind == "CUSTOM":
                kind = f"CUSTOM:{(code.CustomCode() or b'').decode()}"
            custom = op.CustomOptionsAsNumpy() if op.CustomOptionsLength() else None
            ops.append(
                TfOp(
                    index=i,
                    kind=kind,
                    inputs=tuple(int(v) for v in op.InputsAsNumpy()) if op.InputsLength() else (),
                    outputs=tuple(int(v) for v in op.OutputsAsNumpy()),
                    options=_read_options(op),
                    custom_options=b"" if custom is None else custom.tobytes(),
                )
            )
        return TfGraph(
            tensors=tensors,
            ops=tuple(ops),
            inputs=tuple(int(v) for v in sub.InputsAsNumpy()),
            outputs=tuple(int(v) for v in sub.OutputsAsNumpy()),
            version=int(model.Version()),
            description=(model.Description() or b"").decode("utf-8", "replace"),
        )
    except (IndexError, ValueError, KeyError, AttributeError, TypeError, struct.error) as err:
        # A truncated or corrupted flatbuffer surfaces as an out-of-range read somewhere.
        raise BadModelFile(f"{name}: cannot parse TFLite flatbuffer ({err})") from err
