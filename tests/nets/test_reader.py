"""Reading TFLite files and decoding constants, without any reference runtime."""

from __future__ import annotations

import numpy as np
import pytest

from monocap.errors import BadModelFile
from monocap.nets.builder import ConversionError
from monocap.nets.constants import densify, dequantize
from monocap.nets.converter import convert_tflite
from monocap.nets.tflite_graph import DimMeta, Quantization, Sparsity, read_tflite

from .tflite_build import Op, Sparse, T, build


def _softmax_model() -> bytes:
    tensors = [T("x", (1, 4)), T("y", (1, 4))]
    return build(tensors, [Op("SOFTMAX", [0], [1], "SoftmaxOptions", {"Beta": 1.0})], [0], [1])


def test_unsupported_op_names_the_op_and_the_model():
    with pytest.raises(ConversionError, match=r"my_net: unsupported TFLite op\(s\): SOFTMAX"):
        convert_tflite(_softmax_model(), "my_net")


def test_reader_gives_names_shapes_options():
    g = read_tflite(_softmax_model(), "t")
    assert [t.name for t in g.tensors] == ["x", "y"]
    assert g.tensors[0].shape == (1, 4) and g.tensors[0].dtype == np.float32
    assert g.ops[0].kind == "SOFTMAX" and g.ops[0].options == {"Beta": 1.0}
    assert g.inputs == (0,) and g.outputs == (1,)


@pytest.mark.parametrize("cut", [3, 20, 200])
def test_truncated_or_foreign_bytes_are_bad_model_files(cut):
    data = _softmax_model()
    with pytest.raises(BadModelFile):
        read_tflite(data[:cut], "t")
    with pytest.raises(BadModelFile, match="not a TFLite"):
        read_tflite(b"\x00" * 64, "t")


def _csr(segments: list[int], indices: list[int]) -> DimMeta:
    return DimMeta(False, 0, np.array(segments), np.array(indices))


def _dense(size: int) -> DimMeta:
    return DimMeta(True, size, np.zeros(0, np.int64), np.zeros(0, np.int64))


def test_densify_csr_by_hand():
    # Rows dense, columns CSR: [[0, 7, 0], [5, 0, 6]].
    sp = Sparsity((0, 1), (), (_dense(2), _csr([0, 1, 3], [1, 0, 2])))
    out = densify(np.array([7, 5, 6], np.float16), (2, 3), sp)
    assert out.dtype == np.float16
    assert np.array_equal(out, np.array([[0, 7, 0], [5, 0, 6]], np.float16))


def test_densify_column_major_traversal():
    # Traversal order (1, 0): columns outer, rows inner, all dense.
    sp = Sparsity((1, 0), (), (_dense(3), _dense(2)))
    out = densify(np.arange(6, dtype=np.float32), (2, 3), sp)
    assert np.array_equal(out, np.arange(6, dtype=np.float32).reshape(3, 2).T)


def test_densify_blocks_by_hand():
    # 4x4 in 2x2 blocks; block (0,1) and block (1,0) stored, dense inside.
    sp = Sparsity((0, 1, 2, 3), (0, 1), (_dense(2), _csr([0, 1, 2], [1, 0]), _dense(2), _dense(2)))
    out = densify(np.arange(1, 9, dtype=np.float32), (4, 4), sp)
    want = np.zeros((4, 4), np.float32)
    want[0:2, 2:4] = [[1, 2], [3, 4]]
    want[2:4, 0:2] = [[5, 6], [7, 8]]
    assert np.array_equal(out, want)


def test_densify_rejects_inconsistent_metadata():
    sp = Sparsity((0, 1), (), (_dense(2), _csr([0, 1, 3], [1, 0, 2])))
    with pytest.raises(ValueError, match="stores 2 values"):
        densify(np.array([7, 5], np.float32), (2, 3), sp)


def test_dequantize_float16_and_int8_per_channel():
    h = np.array([0.1, -2.5, 65504.0], np.float16)
    assert np.array_equal(dequantize(h, None), h.astype(np.float32))
    q = np.array([[-128, 0, 127], [1, 2, 3]], np.int8)
    quant = Quantization(np.array([0.5, 0.25], np.float32), np.array([0, 2]), axis=0)
    want = np.array([[-64.0, 0.0, 63.5], [-0.25, 0.0, 0.25]], np.float32)
    np.testing.assert_array_equal(dequantize(q, quant), want)
    with pytest.raises(ValueError, match="without quantisation"):
        dequantize(q, None)


def test_sparse_reader_round_trip():
    sp = Sparse([0, 1], [("dense", 2), ("csr", [0, 1, 3], [1, 0, 2])])
    tensors = [
        T("x", (2, 3)),
        T("w", (2, 3), data=np.array([7, 5, 6], np.float32), sparsity=sp),
        T("d", (2, 3)),
        T("y", (2, 3)),
    ]
    ops = [Op("DENSIFY", [1], [2]), Op("ADD", [0, 2], [3], "AddOptions", {})]
    t = read_tflite(build(tensors, ops, [0], [3]), "t").tensors[1]
    assert t.sparsity is not None and t.data.shape == (3,)
    assert np.array_equal(densify(t.data, t.shape, t.sparsity), [[0, 7, 0], [5, 0, 6]])
