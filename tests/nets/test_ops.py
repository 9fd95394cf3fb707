"""Each supported op on tiny hand-made TFLite models: our ONNX on onnxruntime vs ai-edge-litert."""

from __future__ import annotations

import math
import struct

import numpy as np
import onnxruntime as ort
import pytest

from monocap.nets.converter import convert_tflite

from .tflite_build import ACT, PADDING, Op, Sparse, T, build

litert = pytest.importorskip("ai_edge_litert.interpreter", reason="ai-edge-litert (dev extra)")


def run_litert(data: bytes, xs: list[np.ndarray]) -> list[np.ndarray]:
    interp = litert.Interpreter(model_content=data)
    interp.allocate_tensors()
    for d, x in zip(interp.get_input_details(), xs, strict=True):
        interp.set_tensor(d["index"], x)
    interp.invoke()
    return [interp.get_tensor(d["index"]).copy() for d in interp.get_output_details()]


def run_onnx(data: bytes, xs: list[np.ndarray], fusions: bool = True) -> list[np.ndarray]:
    model = convert_tflite(data, "tiny", ort_fusions=fusions)
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    sess = ort.InferenceSession(model.SerializeToString(), opts, providers=["CPUExecutionProvider"])
    return sess.run(None, {i.name: x for i, x in zip(sess.get_inputs(), xs, strict=True)})


def check(tensors, ops, inputs, outputs, atol=2e-5, seed=0, lo=-2.0, hi=2.0):
    data = build(tensors, ops, inputs, outputs)
    rng = np.random.default_rng(seed)
    xs = [rng.uniform(lo, hi, tensors[i].shape).astype(np.float32) for i in inputs]
    ref = run_litert(data, xs)
    for fusions in (True, False):
        ours = run_onnx(data, xs, fusions)
        for r, o in zip(ref, ours, strict=True):
            assert o.shape == r.shape
            np.testing.assert_allclose(o, r, atol=atol, rtol=1e-5)
    return data


def out_size(size: int, k: int, s: int, d: int, padding: str) -> int:
    if padding == "SAME":
        return math.ceil(size / s)
    return math.ceil((size - (k - 1) * d) / s)


W_RNG = np.random.default_rng(42)


def weights(*shape: int) -> np.ndarray:
    return W_RNG.standard_normal(shape).astype(np.float32) * 0.5


@pytest.mark.parametrize(
    "h,w,k,s,d,padding,act",
    [
        (7, 6, 3, 1, 1, "SAME", "NONE"),
        (7, 6, 3, 2, 1, "SAME", "RELU6"),  # odd size: the extra pad row goes after
        (8, 8, 5, 2, 1, "SAME", "RELU"),
        (7, 9, 3, 2, 1, "VALID", "RELU_N1_TO_1"),
        (9, 9, 3, 1, 2, "SAME", "RELU"),
    ],
)
def test_conv_2d(h, w, k, s, d, padding, act):
    cin, cout = 3, 4
    oh, ow = out_size(h, k, s, d, padding), out_size(w, k, s, d, padding)
    tensors = [
        T("x", (1, h, w, cin)),
        T("w", (cout, k, k, cin), data=weights(cout, k, k, cin)),
        T("b", (cout,), data=weights(cout)),
        T("y", (1, oh, ow, cout)),
    ]
    opts = {
        "Padding": PADDING[padding],
        "StrideW": s,
        "StrideH": s,
        "DilationWFactor": d,
        "DilationHFactor": d,
        "FusedActivationFunction": ACT[act],
    }
    check(tensors, [Op("CONV_2D", [0, 1, 2], [3], "Conv2DOptions", opts)], [0], [3])


@pytest.mark.parametrize("act,s", [("NONE", 1), ("RELU6", 2)])
def test_conv_with_one_output_channel(act, s):
    tensors = [
        T("x", (1, 9, 8, 6)),
        T("w", (1, 3, 3, 6), data=weights(1, 3, 3, 6)),
        T("b", (1,), data=weights(1)),
        T("y", (1, math.ceil(9 / s), 4 if s == 2 else 8, 1)),
    ]
    opts = {
        "Padding": 0,
        "StrideW": s,
        "StrideH": s,
        "DilationWFactor": 1,
        "DilationHFactor": 1,
        "FusedActivationFunction": ACT[act],
    }
    data = check(tensors, [Op("CONV_2D", [0, 1, 2], [3], "Conv2DOptions", opts)], [0], [3])
    assert "ReduceSum" in [n.op_type for n in convert_tflite(data, "tiny").graph.node]


def test_fused_tanh_is_refused_naming_op_and_model():
    from monocap.nets.builder import ConversionError

    tensors = [T("x", (1, 4, 4, 1)), T("w", (1, 1, 1, 1), data=[[[[2.0]]]]), T("y", (1, 4, 4, 1))]
    opts = {"Padding": 0, "StrideW": 1, "StrideH": 1, "FusedActivationFunction": ACT["TANH"]}
    data = build(tensors, [Op("CONV_2D", [0, 1, -1], [2], "Conv2DOptions", opts)], [0], [2])
    with pytest.raises(ConversionError, match=r"tiny: CONV_2D \(op #0\).*fused activation 4"):
        convert_tflite(data, "tiny")


@pytest.mark.parametrize("mult,s,padding", [(1, 1, "SAME"), (2, 2, "SAME"), (1, 2, "VALID")])
def test_depthwise_conv_2d(mult, s, padding):
    h, w, c, k = 9, 8, 3, 3
    oh, ow = out_size(h, k, s, 1, padding), out_size(w, k, s, 1, padding)
    tensors = [
        T("x", (1, h, w, c)),
        T("w", (1, k, k, c * mult), data=weights(1, k, k, c * mult)),
        T("b", (c * mult,), data=weights(c * mult)),
        T("y", (1, oh, ow, c * mult)),
    ]
    opts = {
        "Padding": PADDING[padding],
        "StrideW": s,
        "StrideH": s,
        "DepthMultiplier": mult,
        "DilationWFactor": 1,
        "DilationHFactor": 1,
    }
    check(
        tensors, [Op("DEPTHWISE_CONV_2D", [0, 1, 2], [3], "DepthwiseConv2DOptions", opts)], [0], [3]
    )


def test_float16_weights_through_dequantize_are_exact():
    # DEQUANTIZE of a float16 constant must fold to exactly the widened float32 values.
    w16 = weights(4, 3, 3, 2).astype(np.float16)
    tensors = [
        T("x", (1, 5, 5, 2)),
        T("w16", w16.shape, np.float16, data=w16),
        T("w", w16.shape),
        T("y", (1, 5, 5, 4)),
        T("b", (4,), data=weights(4)),
    ]
    ops = [
        Op("DEQUANTIZE", [1], [2]),
        Op(
            "CONV_2D",
            [0, 2, 4],
            [3],
            "Conv2DOptions",
            {"Padding": 0, "StrideW": 1, "StrideH": 1, "DilationWFactor": 1, "DilationHFactor": 1},
        ),
    ]
    data = check(tensors, ops, [0], [3])
    from monocap.nets.builder import Builder
    from monocap.nets.ops import OPS
    from monocap.nets.tflite_graph import read_tflite

    g = read_tflite(data, "t")
    b = Builder(g, "t")
    OPS["DEQUANTIZE"](b, g.ops[0])
    assert b.folded[2].dtype == np.float32
    assert np.array_equal(b.folded[2], w16.astype(np.float32))


def test_int8_per_channel_dequantize():
    q = W_RNG.integers(-127, 128, size=(3, 1, 1, 2)).astype(np.int8)
    tensors = [
        T("x", (1, 4, 4, 2)),
        T("q", q.shape, np.int8, data=q, scale=[0.1, 0.02, 0.5], zero_point=[0, 3, -2], axis=0),
        T("w", q.shape),
        T("y", (1, 4, 4, 3)),
        T("b", (3,), data=weights(3)),
    ]
    ops = [
        Op("DEQUANTIZE", [1], [2]),
        Op(
            "CONV_2D",
            [0, 2, 4],
            [3],
            "Conv2DOptions",
            {"Padding": 1, "StrideW": 1, "StrideH": 1, "DilationWFactor": 1, "DilationHFactor": 1},
        ),
    ]
    check(tensors, ops, [0], [3])


def test_densify_csr_fp16_weights():
    # The pose detector's layout: dense over (O, 1, 1), CSR over the input channels.
    dense = weights(4, 1, 1, 6).astype(np.float16)
    dense[np.abs(dense) < 0.4] = 0
    seg, idx, vals = [0], [], []
    for o in range(4):
        nz = np.flatnonzero(dense[o, 0, 0])
        idx += nz.tolist()
        vals += dense[o, 0, 0, nz].tolist()
        seg.append(len(idx))
    sp = Sparse([0, 1, 2, 3], [("dense", 4), ("dense", 1), ("dense", 1), ("csr", seg, idx)])
    tensors = [
        T("x", (1, 3, 3, 6)),
        T("ws", dense.shape, np.float16, data=np.array(vals, np.float16), sparsity=sp),
        T("w16", dense.shape, np.float16),
        T("w", dense.shape),
        T("y", (1, 3, 3, 4)),
        T("b", (4,), data=weights(4)),
    ]
    ops = [
        Op("DENSIFY", [1], [2]),
        Op("DEQUANTIZE", [2], [3]),
        Op(
            "CONV_2D",
            [0, 3, 5],
            [4],
            "Conv2DOptions",
            {"Padding": 0, "StrideW": 1, "StrideH": 1, "DilationWFactor": 1, "DilationHFactor": 1},
        ),
    ]
    check(tensors, ops, [0], [4])


def test_densify_block_sparse_against_litert():
    # A 4x4 matrix in 2x2 blocks; block rows dense, block columns CSR, blocks dense inside.
    dense = np.zeros((4, 4), np.float32)
    dense[0:2, 2:4] = [[1, 2], [3, 4]]
    dense[2:4, 0:2] = [[5, 6], [7, 8]]
    dense[2:4, 2:4] = [[9, 10], [11, 12]]
    sp = Sparse(
        [0, 1, 2, 3],
        [("dense", 2), ("csr", [0, 1, 3], [1, 0, 1]), ("dense", 2), ("dense", 2)],
        block_map=[0, 1],
    )
    vals = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12], np.float32)
    tensors = [
        T("x", (4, 4)),
        T("ws", (4, 4), data=vals, sparsity=sp),
        T("w", (4, 4)),
        T("y", (4, 4)),
    ]
    ops = [Op("DENSIFY", [1], [2]), Op("ADD", [0, 2], [3], "AddOptions", {})]
    data = check(tensors, ops, [0], [3])
    from monocap.nets.constants import densify
    from monocap.nets.tflite_graph import read_tflite

    t = read_tflite(data, "t").tensors[1]
    assert np.array_equal(densify(t.data, t.shape, t.sparsity), dense)


@pytest.mark.parametrize(
    "kind,table", [("ADD", "AddOptions"), ("MUL", "MulOptions"), ("SUB", "SubOptions")]
)
def test_binary_ops(kind, table):
    c = 5
    tensors = [
        T("a", (1, 4, 3, c)),
        T("b", (1, 4, 3, c)),
        T("k", (c,), data=weights(c)),
        T("ab", (1, 4, 3, c)),
        T("y", (1, 4, 3, c)),
        T("s", (1, 1, 1, 1), data=[[[[1.5]]]]),
        T("z", (1, 4, 3, c)),
    ]
    ops = [
        Op(kind, [0, 1], [3], table, {"FusedActivationFunction": ACT["RELU6"]}),
        Op(kind, [3, 2], [4], table, {}),
        Op(kind, [4, 5], [6], table, {}),
    ]
    check(tensors, ops, [0, 1], [6])


def test_pad_spatial_and_channels():
    pads = np.array([[0, 0], [1, 2], [0, 3], [0, 4]], np.int32)
    tensors = [T("x", (1, 3, 4, 2)), T("p", (4, 2), np.int32, data=pads), T("y", (1, 6, 7, 6))]
    check(tensors, [Op("PAD", [0, 1], [2], "PadOptions", {})], [0], [2])


@pytest.mark.parametrize("before,after", [(0, 5), (2, 3)])
def test_channel_only_pad_feeding_a_residual_add(before, after):
    # The BlazeBlock skip path: max-pool, widen channels with zeros, add to the conv branch.
    c = 3
    pads = np.array([[0, 0], [0, 0], [0, 0], [before, after]], np.int32)
    wide = c + before + after
    tensors = [
        T("x", (1, 6, 6, c)),
        T("p", (4, 2), np.int32, data=pads),
        T("mp", (1, 3, 3, c)),
        T("padded", (1, 3, 3, wide)),
        T("w", (wide, 2, 2, c), data=weights(wide, 2, 2, c)),
        T("b", (wide,), data=weights(wide)),
        T("conv", (1, 3, 3, wide)),
        T("y", (1, 3, 3, wide)),
    ]
    ops = [
        Op(
            "MAX_POOL_2D",
            [0],
            [2],
            "Pool2DOptions",
            {"Padding": 1, "StrideW": 2, "StrideH": 2, "FilterWidth": 2, "FilterHeight": 2},
        ),
        Op("PAD", [2, 1], [3], "PadOptions", {}),
        Op(
            "CONV_2D",
            [0, 4, 5],
            [6],
            "Conv2DOptions",
            {"Padding": 1, "StrideW": 2, "StrideH": 2, "DilationWFactor": 1, "DilationHFactor": 1},
        ),
        Op("ADD", [6, 3], [7], "AddOptions", {}),
    ]
    data = check(tensors, ops, [0], [7])
    assert "Pad" not in [n.op_type for n in convert_tflite(data, "tiny").graph.node]


@pytest.mark.parametrize("kind", ["MAX_POOL_2D", "AVERAGE_POOL_2D"])
@pytest.mark.parametrize("padding", ["SAME", "VALID"])
def test_pools(kind, padding):
    h, w, k, s = 7, 6, 3, 2
    oh, ow = out_size(h, k, s, 1, padding), out_size(w, k, s, 1, padding)
    opts = {
        "Padding": PADDING[padding],
        "StrideW": s,
        "StrideH": s,
        "FilterWidth": k,
        "FilterHeight": k,
    }
    tensors = [T("x", (1, h, w, 3)), T("y", (1, oh, ow, 3))]
    check(tensors, [Op(kind, [0], [1], "Pool2DOptions", opts)], [0], [1])


def test_reshape_of_a_spatial_map_keeps_nhwc_order():
    tensors = [
        T("x", (1, 3, 4, 5)),
        T("w", (5, 1, 1, 5), data=weights(5, 1, 1, 5)),
        T("c", (1, 3, 4, 5)),
        T("shape", (3,), np.int32, data=[1, 12, 5]),
        T("y", (1, 12, 5)),
        T("b", (5,), data=weights(5)),
    ]
    ops = [
        Op(
            "CONV_2D",
            [0, 1, 5],
            [2],
            "Conv2DOptions",
            {"Padding": 0, "StrideW": 1, "StrideH": 1, "DilationWFactor": 1, "DilationHFactor": 1},
        ),
        Op("RESHAPE", [2, 3], [4], "ReshapeOptions", {}),
    ]
    check(tensors, ops, [0], [4])


def test_concatenation_4d_and_3d():
    tensors = [
        T("a", (1, 2, 3, 2)),
        T("b", (1, 2, 3, 3)),
        T("ab", (1, 2, 3, 5)),
        T("s", (3,), np.int32, data=[1, 6, 5]),
        T("r", (1, 6, 5)),
        T("q", (1, 4, 5)),
        T("y", (1, 10, 5)),
    ]
    ops = [
        Op("CONCATENATION", [0, 1], [2], "ConcatenationOptions", {"Axis": -1}),
        Op("RESHAPE", [2, 3], [4], "ReshapeOptions", {}),
        Op("CONCATENATION", [4, 5], [6], "ConcatenationOptions", {"Axis": 1}),
    ]
    check(tensors, ops, [0, 1, 5], [6])


@pytest.mark.parametrize("align,half", [(False, False), (True, False), (False, True)])
@pytest.mark.parametrize("size", [(10, 8), (7, 11), (3, 2)])
def test_resize_bilinear(align, half, size):
    tensors = [
        T("x", (1, 5, 4, 3)),
        T("size", (2,), np.int32, data=list(size)),
        T("y", (1, *size, 3)),
    ]
    opts = {"AlignCorners": align, "HalfPixelCenters": half}
    check(tensors, [Op("RESIZE_BILINEAR", [0, 1], [2], "ResizeBilinearOptions", opts)], [0], [2])


def test_depth_to_space():
    tensors = [T("x", (1, 3, 2, 12)), T("y", (1, 6, 4, 3))]
    check(
        tensors, [Op("DEPTH_TO_SPACE", [0], [1], "DepthToSpaceOptions", {"BlockSize": 2})], [0], [1]
    )


def test_prelu_and_unary_ops():
    c = 4
    tensors = [
        T("x", (1, 3, 3, c)),
        T("alpha", (1, 1, c), data=weights(1, 1, c)),
        T("p", (1, 3, 3, c)),
        T("r", (1, 3, 3, c)),
        T("l", (1, 3, 3, c)),
        T("hs", (1, 3, 3, c)),
        T("t", (1, 3, 3, c)),
        T("r6", (1, 3, 3, c)),
    ]
    ops = [
        Op("PRELU", [0, 1], [2]),
        Op("RELU", [0], [3]),
        Op("LOGISTIC", [0], [4]),
        Op("HARD_SWISH", [0], [5]),
        Op("TANH", [0], [6]),
        Op("RELU6", [0], [7]),
    ]
    check(tensors, ops, [0], [2, 3, 4, 5, 6, 7], lo=-8.0, hi=8.0)


@pytest.mark.parametrize("keep", [False, True])
def test_mean_then_fully_connected(keep):
    c, o = 6, 4
    mean_shape = (1, 1, 1, c) if keep else (1, c)
    tensors = [
        T("x", (1, 5, 4, c)),
        T("axes", (2,), np.int32, data=[1, 2]),
        T("m", mean_shape),
        T("w", (o, c), data=weights(o, c)),
        T("b", (o,), data=weights(o)),
        T("y", (1, o)),
    ]
    ops = [
        Op("MEAN", [0, 1], [2], "ReducerOptions", {"KeepDims": keep}),
        Op(
            "FULLY_CONNECTED",
            [2, 3, 4],
            [5],
            "FullyConnectedOptions",
            {"FusedActivationFunction": ACT["RELU"]},
        ),
    ]
    check(tensors, ops, [0], [5])


def test_fully_connected_over_a_spatial_map_flattens_in_nhwc_order():
    tensors = [
        T("x", (1, 2, 3, 4)),
        T("w", (4, 1, 1, 4), data=weights(4, 1, 1, 4)),
        T("c", (1, 2, 3, 4)),
        T("fw", (5, 24), data=weights(5, 24)),
        T("y", (1, 5)),
        T("b", (4,), data=weights(4)),
    ]
    ops = [
        Op(
            "CONV_2D",
            [0, 1, 5],
            [2],
            "Conv2DOptions",
            {"Padding": 0, "StrideW": 1, "StrideH": 1, "DilationWFactor": 1, "DilationHFactor": 1},
        ),
        Op("FULLY_CONNECTED", [2, 3, -1], [4], "FullyConnectedOptions", {}),
    ]
    check(tensors, ops, [0], [4])


@pytest.mark.parametrize(
    "begin,end,strides,bm,em,sm,out",
    [
        ([0, 1, 0, 0], [1, 3, 4, 2], [1, 1, 1, 1], 0, 0, 0, (1, 2, 4, 2)),
        ([0, 0, 0, 1], [1, 0, 0, 3], [1, 1, 2, 1], 0b0110, 0b0110, 0, (1, 3, 2, 2)),
        ([0, 2, 0, 0], [1, 3, 4, 3], [1, 1, 1, 1], 0, 0, 0b0010, (1, 4, 3)),
        ([0, -1, 0, 0], [1, 0, 4, 3], [1, -1, 1, 1], 0, 0b0010, 0, (1, 3, 4, 3)),
    ],
)
def test_strided_slice(begin, end, strides, bm, em, sm, out):
    tensors = [
        T("x", (1, 3, 4, 3)),
        T("b", (4,), np.int32, data=begin),
        T("e", (4,), np.int32, data=end),
        T("s", (4,), np.int32, data=strides),
        T("y", out),
    ]
    opts = {"BeginMask": bm, "EndMask": em, "ShrinkAxisMask": sm}
    check(tensors, [Op("STRIDED_SLICE", [0, 1, 2, 3], [4], "StridedSliceOptions", opts)], [0], [4])


@pytest.mark.parametrize(
    "padding,stride,k,size", [("SAME", 2, 2, 4), ("SAME", 2, 3, 4), ("VALID", 2, 3, 3)]
)
def test_transpose_conv_builtin(padding, stride, k, size):
    cin, cout = 3, 2
    oh = size * stride if padding == "SAME" else (size - 1) * stride + k
    tensors = [
        T("shape", (4,), np.int32, data=[1, oh, oh, cout]),
        T("w", (cout, k, k, cin), data=weights(cout, k, k, cin)),
        T("x", (1, size, size, cin)),
        T("y", (1, oh, oh, cout)),
    ]
    opts = {"Padding": PADDING[padding], "StrideW": stride, "StrideH": stride}
    check(tensors, [Op("TRANSPOSE_CONV", [0, 1, 2], [3], "TransposeConvOptions", opts)], [2], [3])


def test_mediapipe_convolution2d_transpose_bias():
    cin, cout = 4, 2
    raw = struct.pack("<3i", 1, 2, 2)  # TfLiteTransposeConvParams: SAME, stride 2x2
    tensors = [
        T("x", (1, 3, 3, cin)),
        T("w", (cout, 2, 2, cin), data=weights(cout, 2, 2, cin)),
        T("b", (cout,), data=weights(cout)),
        T("y", (1, 6, 6, cout)),
    ]
    op = Op("CUSTOM:Convolution2DTransposeBias", [0, 1, 2], [3], custom_options=raw)
    try:
        check(tensors, [op], [0], [3])
    except ValueError as err:  # a LiteRT build without MediaPipe's custom op
        pytest.skip(f"LiteRT cannot run the custom op: {err}")


def test_conv_add_relu6_fusion_matches_and_fuses():
    c = 8
    conv = {"Padding": 0, "StrideW": 1, "StrideH": 1, "DilationWFactor": 1, "DilationHFactor": 1}
    tensors = [
        T("x", (1, 6, 6, c)),
        T("w1", (c, 3, 3, c), data=weights(c, 3, 3, c)),
        T("a", (1, 6, 6, c)),
        T("w2", (c, 1, 1, c), data=weights(c, 1, 1, c)),
        T("b2", (c,), data=weights(c)),
        T("bo", (1, 6, 6, c)),
        T("y", (1, 6, 6, c)),
        T("b1", (c,), data=weights(c)),
    ]
    ops = [
        Op("CONV_2D", [0, 1, 7], [2], "Conv2DOptions", {**conv, "FusedActivationFunction": 3}),
        Op("CONV_2D", [2, 3, 4], [5], "Conv2DOptions", conv),
        Op("ADD", [5, 2], [6], "AddOptions", {"FusedActivationFunction": ACT["RELU6"]}),
    ]
    data = check(tensors, ops, [0], [6])
    model = convert_tflite(data, "tiny")
    assert [n.op_type for n in model.graph.node].count("FusedConv") == 1
    plain = convert_tflite(data, "tiny", ort_fusions=False)
    assert all(n.domain in ("", "ai.onnx") for n in plain.graph.node)


@pytest.mark.parametrize("kind", ["float16", "int8", "sparse"])
def test_constant_decoding_is_bit_exact(kind):
    # y = 0 + W: any difference between our folded W and LiteRT's decoded W would show.
    shape = (3, 1, 1, 5)
    tensors = [T("x", shape), None, T("wf", shape), T("y", shape)]
    ops = [Op("DEQUANTIZE", [1], [2]), Op("ADD", [0, 2], [3], "AddOptions", {})]
    if kind == "float16":
        w = (weights(*shape) * 1000).astype(np.float16)
        tensors[1] = T("w", shape, np.float16, data=w)
    elif kind == "int8":
        q = W_RNG.integers(-128, 128, size=shape).astype(np.int8)
        tensors[1] = T(
            "w", shape, np.int8, data=q, scale=[0.0137, 0.71, 3.3e-5], zero_point=[0, -3, 7], axis=0
        )
    else:
        dense = weights(*shape).astype(np.float16)
        dense[np.abs(dense) < 0.3] = 0
        seg, idx, vals = [0], [], []
        for o in range(shape[0]):
            nz = np.flatnonzero(dense[o, 0, 0])
            idx += nz.tolist()
            vals += dense[o, 0, 0, nz].tolist()
            seg.append(len(idx))
        sp = Sparse([0, 1, 2, 3], [("dense", 3), ("dense", 1), ("dense", 1), ("csr", seg, idx)])
        tensors[1] = T("w", shape, np.float16, data=np.array(vals, np.float16), sparsity=sp)
        tensors.append(T("w16", shape, np.float16))
        ops = [Op("DENSIFY", [1], [4]), Op("DEQUANTIZE", [4], [2])] + ops[1:]
    data = build(tensors, ops, [0], [3])
    x = np.zeros(shape, np.float32)
    ref = run_litert(data, [x])[0]
    for fusions in (True, False):
        assert np.array_equal(run_onnx(data, [x], fusions)[0], ref)


def test_unfusing_for_cuda_gives_the_same_numbers():
    # On a GPU the FusedConv(Clip) nodes are turned back into Conv, Add, Clip.
    from monocap.nets.ort_fusion import unfuse_conv_add_clip

    c = 16
    conv = {"Padding": 0, "StrideW": 1, "StrideH": 1, "DilationWFactor": 1, "DilationHFactor": 1}
    tensors = [
        T("x", (1, 5, 5, c)),
        T("w1", (c, 3, 3, c), data=weights(c, 3, 3, c)),
        T("a", (1, 5, 5, c)),
        T("w2", (c, 1, 1, c), data=weights(c, 1, 1, c)),
        T("b2", (c,), data=weights(c)),
        T("bo", (1, 5, 5, c)),
        T("y", (1, 5, 5, c)),
        T("b1", (c,), data=weights(c)),
    ]
    ops = [
        Op("CONV_2D", [0, 1, 7], [2], "Conv2DOptions", {**conv, "FusedActivationFunction": 3}),
        Op("CONV_2D", [2, 3, 4], [5], "Conv2DOptions", conv),
        Op("ADD", [5, 2], [6], "AddOptions", {"FusedActivationFunction": ACT["RELU6"]}),
    ]
    model = convert_tflite(build(tensors, ops, [0], [6]), "tiny")
    x = np.random.default_rng(3).uniform(-2, 2, (1, 5, 5, c)).astype(np.float32)
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    fused = ort.InferenceSession(model.SerializeToString(), opts).run(None, {"x": x})[0]
    assert unfuse_conv_add_clip(model) == 1
    assert all(n.domain in ("", "ai.onnx") for n in model.graph.node)
    plain = ort.InferenceSession(model.SerializeToString(), opts).run(None, {"x": x})[0]
    np.testing.assert_allclose(plain, fused, atol=1e-5)
