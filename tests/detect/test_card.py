"""Plug-in networks of the paper's kind: a tiny ONNX graph whose output is a known field."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from monocap import pof
from monocap.detect.card import NetworkCard, card_input, run_card_network
from monocap.detect.geometry import Roi, apply_affine
from monocap.detect.measure import BODY_PARTS, MAP_SIZE, map_to_image
from monocap.detect.networks import open_plugin_model
from monocap.errors import UsageError

K, P = 18, 17


def _known_pose(seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(6, 40, size=(K, 2)).astype(np.float32)
    d = rng.normal(size=(P, 3))
    return xy, (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def _card_dict() -> dict:
    # The graph's S output has a background channel first; L is stored z, y, x per part.
    return {
        "input": "image",
        "input_size": 368,
        "layout": "NCHW",
        "color": "RGB",
        "mean": [128, 128, 128],
        "std": [256, 256, 256],
        "S": {"output": "heatmaps", "channels": list(range(1, K + 1))},
        "L": {"output": "pofs", "channels": [3 * p + c for p in range(P) for c in (2, 1, 0)]},
        "output_layout": "NCHW",
    }


def _tiny_network(path, s: np.ndarray, l_maps: np.ndarray) -> None:
    """ONNX graph: image (1,3,368,368) -> known S and L (plus 0 x the image mean, so the
    input is really read), written to ``path``."""
    s_out = np.concatenate([np.zeros((1, MAP_SIZE, MAP_SIZE), np.float32), s])[None]
    l_swapped = l_maps.reshape(P, 3, MAP_SIZE, MAP_SIZE)[:, ::-1].reshape(
        1, 3 * P, MAP_SIZE, MAP_SIZE
    )
    inits = [
        numpy_helper.from_array(s_out.astype(np.float32), "S_const"),
        numpy_helper.from_array(np.ascontiguousarray(l_swapped, np.float32), "L_const"),
        numpy_helper.from_array(np.zeros((1,), np.float32), "zero"),
    ]
    nodes = [
        helper.make_node("ReduceMean", ["image"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["S_const", "z"], ["heatmaps"]),
        helper.make_node("Add", ["L_const", "z"], ["pofs"]),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny_pof_net",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 368, 368])],
        [
            helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, list(s_out.shape)),
            helper.make_tensor_value_info(
                "pofs", TensorProto.FLOAT, [1, 3 * P, MAP_SIZE, MAP_SIZE]
            ),
        ],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


@pytest.fixture
def plugin(tmp_path):
    xy, d = _known_pose()
    s = pof.rasterise_heatmaps(xy, np.ones(K), (MAP_SIZE, MAP_SIZE))
    l_maps = pof.rasterise_pofs(xy, d, BODY_PARTS, (MAP_SIZE, MAP_SIZE))
    _tiny_network(tmp_path / "net.onnx", s, l_maps)
    card = NetworkCard.from_dict(_card_dict(), K, P)
    return open_plugin_model(tmp_path / "net.onnx"), card, xy, d


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1)))


def test_measurements_come_from_the_plugin_maps(plugin) -> None:
    model, card, xy, d = plugin
    image = np.random.default_rng(0).integers(0, 255, (400, 500, 3), dtype=np.uint8)
    roi = Roi(250.0, 200.0, 300.0, 300.0, 0.3)
    m = run_card_network(model, card, image, roi, BODY_PARTS)
    expected = apply_affine(map_to_image(roi), xy)
    cell = 300.0 / MAP_SIZE
    assert np.abs(m.xy - expected).max() < 0.5 * cell
    assert _angles(m.direction, d).max() < 1.0
    assert m.S.shape == (K, MAP_SIZE, MAP_SIZE) and m.L.shape == (3 * P, MAP_SIZE, MAP_SIZE)
    assert (m.dir_conf > 0.2).all()


def test_mirrored_crop_is_mirrored_back(plugin) -> None:
    model, card, xy, d = plugin
    image = np.zeros((300, 300, 3), np.uint8)
    roi = Roi(150.0, 150.0, 200.0, 200.0, 0.0)
    m = run_card_network(model, card, image, roi, BODY_PARTS, flip=True)
    # The network's (constant) answer is read as a mirrored crop: x mirrors, L's x negates.
    mirrored = xy.copy()
    mirrored[:, 0] = (MAP_SIZE - 1) - mirrored[:, 0]
    expected = apply_affine(map_to_image(roi), mirrored)
    assert np.abs(m.xy - expected).max() < 0.5 * 200.0 / MAP_SIZE
    assert _angles(m.direction, d * np.array([-1.0, 1.0, 1.0])).max() < 1.0


def test_card_input_layout_and_normalisation() -> None:
    card = NetworkCard.from_dict(_card_dict(), K, P)
    crop = np.zeros((368, 368, 3), np.uint8)
    crop[..., 0] = 255  # blue in BGR
    x = card_input(crop, card)
    assert x.shape == (1, 3, 368, 368)
    np.testing.assert_allclose(x[0, 2], (255 - 128) / 256)  # RGB order: blue is channel 2
    np.testing.assert_allclose(x[0, 0], -0.5)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"layout": "CHW"}, "layout"),
        ({"color": "YUV"}, "color"),
        ({"S": {"output": "s", "channels": [0, 1]}}, "S needs 18"),
        ({"std": [1, 0, 1]}, "std"),
    ],
)
def test_bad_cards_are_user_errors(tmp_path, change, message) -> None:
    path = tmp_path / "card.json"
    path.write_text(json.dumps({**_card_dict(), **change}))
    with pytest.raises(UsageError, match=message):
        NetworkCard.load(path, K, P)
    path.write_text("{not json")
    with pytest.raises(UsageError, match="cannot read"):
        NetworkCard.load(path, K, P)
