"""Build tiny TFLite flatbuffers by hand, for op-by-op tests against ai-edge-litert.

Uses the generated builder helpers of the `tflite` package (``<Table>Start``,
``<Table>Add<Field>``, ``<Table>End``). Only what the tests need: float/int tensors,
optional constant data, sparsity and affine quantisation, builtin ops with scalar option
fields, and custom ops with raw option bytes.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

import flatbuffers
import numpy as np
import tflite

TYPES = {
    np.dtype(np.float32): 0,
    np.dtype(np.float16): 1,
    np.dtype(np.int32): 2,
    np.dtype(np.uint8): 3,
    np.dtype(np.int64): 4,
    np.dtype(np.int8): 9,
}
PADDING = {"SAME": 0, "VALID": 1}
ACT = {"NONE": 0, "RELU": 1, "RELU_N1_TO_1": 2, "RELU6": 3, "TANH": 4}


@dataclass
class Sparse:
    """TFLite sparsity: ``dims`` per level, each ``("dense", size)`` or ``("csr", seg, idx)``."""

    traversal_order: list[int]
    dims: list[tuple]
    block_map: list[int] = field(default_factory=list)


@dataclass
class T:
    """A tensor; ``data`` makes it a constant (for sparse ones: the stored values)."""

    name: str
    shape: tuple[int, ...]
    dtype: type = np.float32
    data: np.ndarray | None = None
    sparsity: Sparse | None = None
    scale: list[float] | None = None
    zero_point: list[int] | None = None
    axis: int = 0


@dataclass
class Op:
    """An operator: builtin ``kind`` (``"CONV_2D"``) or ``"CUSTOM:<code>"``."""

    kind: str
    inputs: list[int]
    outputs: list[int]
    table: str | None = None  # options table, e.g. "Conv2DOptions"
    options: dict = field(default_factory=dict)
    custom_options: bytes = b""


def _vec(b: flatbuffers.Builder, values, dtype) -> int:
    return b.CreateNumpyVector(np.asarray(values, dtype=dtype))


def _index_vector(b: flatbuffers.Builder, values) -> int:
    vec = _vec(b, values, np.int32)
    tflite.Int32VectorStart(b)
    tflite.Int32VectorAddValues(b, vec)
    return tflite.Int32VectorEnd(b)


def _sparsity(b: flatbuffers.Builder, sp: Sparse) -> int:
    metas = []
    for dim in sp.dims:
        if dim[0] == "dense":
            tflite.DimensionMetadataStart(b)
            tflite.DimensionMetadataAddFormat(b, 0)
            tflite.DimensionMetadataAddDenseSize(b, dim[1])
        else:
            seg, idx = _index_vector(b, dim[1]), _index_vector(b, dim[2])
            tflite.DimensionMetadataStart(b)
            tflite.DimensionMetadataAddFormat(b, 1)
            tflite.DimensionMetadataAddArraySegmentsType(b, 1)
            tflite.DimensionMetadataAddArraySegments(b, seg)
            tflite.DimensionMetadataAddArrayIndicesType(b, 1)
            tflite.DimensionMetadataAddArrayIndices(b, idx)
        metas.append(tflite.DimensionMetadataEnd(b))
    order = _vec(b, sp.traversal_order, np.int32)
    block = _vec(b, sp.block_map, np.int32) if sp.block_map else None
    tflite.SparsityParametersStartDimMetadataVector(b, len(metas))
    for m in reversed(metas):
        b.PrependUOffsetTRelative(m)
    dims = b.EndVector()
    tflite.SparsityParametersStart(b)
    tflite.SparsityParametersAddTraversalOrder(b, order)
    if block is not None:
        tflite.SparsityParametersAddBlockMap(b, block)
    tflite.SparsityParametersAddDimMetadata(b, dims)
    return tflite.SparsityParametersEnd(b)


def _options(b: flatbuffers.Builder, table: str, options: dict) -> int:
    mod = importlib.import_module(f"tflite.{table}")
    getattr(mod, f"{table}Start")(b)
    for key, value in options.items():
        getattr(mod, f"{table}Add{key}")(b, value)
    return getattr(mod, f"{table}End")(b)


def _table_vector(b: flatbuffers.Builder, offsets: list[int]) -> int:
    b.StartVector(4, len(offsets), 4)
    for off in reversed(offsets):
        b.PrependUOffsetTRelative(off)
    return b.EndVector()


def build(tensors: list[T], ops: list[Op], inputs: list[int], outputs: list[int]) -> bytes:
    """The TFLite flatbuffer bytes of a one-subgraph model."""
    b = flatbuffers.Builder(1024)
    codes: list[str] = []
    for op in ops:
        if op.kind not in codes:
            codes.append(op.kind)
    # Buffers: 0 is the empty sentinel, then one per constant tensor.
    buffer_of, datas = {}, [b""]
    for i, t in enumerate(tensors):
        if t.data is not None:
            buffer_of[i] = len(datas)
            datas.append(np.ascontiguousarray(np.asarray(t.data, dtype=t.dtype)).tobytes())
    buffers = []
    for raw in datas:
        vec = None
        if raw:
            b.StartVector(1, len(raw), 16)  # 16-byte aligned like the TFLite converter does
            b.head = b.head - len(raw)
            b.Bytes[b.head : b.head + len(raw)] = raw
            vec = b.EndVector()
        tflite.BufferStart(b)
        if vec is not None:
            tflite.BufferAddData(b, vec)
        buffers.append(tflite.BufferEnd(b))
    tensor_offs = []
    for i, t in enumerate(tensors):
        name = b.CreateString(t.name)
        shape = _vec(b, t.shape, np.int32)
        sparsity = _sparsity(b, t.sparsity) if t.sparsity is not None else None
        quant = None
        if t.scale is not None:
            scale = _vec(b, t.scale, np.float32)
            zp = _vec(b, t.zero_point or [0] * len(t.scale), np.int64)
            tflite.QuantizationParametersStart(b)
            tflite.QuantizationParametersAddScale(b, scale)
            tflite.QuantizationParametersAddZeroPoint(b, zp)
            tflite.QuantizationParametersAddQuantizedDimension(b, t.axis)
            quant = tflite.QuantizationParametersEnd(b)
        tflite.TensorStart(b)
        tflite.TensorAddShape(b, shape)
        tflite.TensorAddType(b, TYPES[np.dtype(t.dtype)])
        tflite.TensorAddBuffer(b, buffer_of.get(i, 0))
        tflite.TensorAddName(b, name)
        if quant is not None:
            tflite.TensorAddQuantization(b, quant)
        if sparsity is not None:
            tflite.TensorAddSparsity(b, sparsity)
        tensor_offs.append(tflite.TensorEnd(b))
    op_offs = []
    names = {v: k for k, v in vars(tflite.BuiltinOptions).items() if not k.startswith("_")}
    tags = {v: k for k, v in names.items()}
    for op in ops:
        ins, outs = _vec(b, op.inputs, np.int32), _vec(b, op.outputs, np.int32)
        opts = _options(b, op.table, op.options) if op.table else None
        custom = None
        if op.custom_options:
            custom = _vec(b, np.frombuffer(op.custom_options, np.uint8), np.uint8)
        tflite.OperatorStart(b)
        tflite.OperatorAddOpcodeIndex(b, codes.index(op.kind))
        tflite.OperatorAddInputs(b, ins)
        tflite.OperatorAddOutputs(b, outs)
        if opts is not None:
            tflite.OperatorAddBuiltinOptionsType(b, tags[op.table])
            tflite.OperatorAddBuiltinOptions(b, opts)
        if custom is not None:
            tflite.OperatorAddCustomOptions(b, custom)
        op_offs.append(tflite.OperatorEnd(b))
    code_offs = []
    for kind in codes:
        custom_name = b.CreateString(kind.split(":", 1)[1]) if kind.startswith("CUSTOM:") else None
        code = getattr(tflite.BuiltinOperator, "CUSTOM" if custom_name else kind)
        tflite.OperatorCodeStart(b)
        tflite.OperatorCodeAddDeprecatedBuiltinCode(b, min(code, 127))
        tflite.OperatorCodeAddBuiltinCode(b, code)
        tflite.OperatorCodeAddVersion(b, 1)
        if custom_name is not None:
            tflite.OperatorCodeAddCustomCode(b, custom_name)
        code_offs.append(tflite.OperatorCodeEnd(b))
    t_vec, o_vec = _table_vector(b, tensor_offs), _table_vector(b, op_offs)
    in_vec, out_vec = _vec(b, inputs, np.int32), _vec(b, outputs, np.int32)
    tflite.SubGraphStart(b)
    tflite.SubGraphAddTensors(b, t_vec)
    tflite.SubGraphAddInputs(b, in_vec)
    tflite.SubGraphAddOutputs(b, out_vec)
    tflite.SubGraphAddOperators(b, o_vec)
    sub = tflite.SubGraphEnd(b)
    codes_vec, subs_vec = _table_vector(b, code_offs), _table_vector(b, [sub])
    buf_vec = _table_vector(b, buffers)
    desc = b.CreateString("monocap test model")
    tflite.ModelStart(b)
    tflite.ModelAddVersion(b, 3)
    tflite.ModelAddOperatorCodes(b, codes_vec)
    tflite.ModelAddSubgraphs(b, subs_vec)
    tflite.ModelAddDescription(b, desc)
    tflite.ModelAddBuffers(b, buf_vec)
    b.Finish(tflite.ModelEnd(b), file_identifier=b"TFL3")
    return bytes(b.Output())
