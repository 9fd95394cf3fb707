"""A plug-in card is checked against its ONNX network's real inputs and outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from monocap import pof
from monocap.cli.app import app
from monocap.detect.card import NetworkCard
from monocap.detect.measure import BODY_PARTS, MAP_SIZE
from monocap.detect.networks import open_plugin_model
from monocap.errors import UsageError

from .test_card import K, P, _card_dict, _known_pose, _tiny_network

runner = CliRunner()


@pytest.fixture(scope="module")
def net(tmp_path_factory):
    path = tmp_path_factory.mktemp("net") / "net.onnx"
    xy, d = _known_pose()
    s = pof.rasterise_heatmaps(xy, np.ones(K), (MAP_SIZE, MAP_SIZE))
    l_maps = pof.rasterise_pofs(xy, d, BODY_PARTS, (MAP_SIZE, MAP_SIZE))
    _tiny_network(path, s, l_maps)
    return path


def _with(**change) -> dict:
    card = _card_dict()
    for key, value in change.items():
        if key in ("S", "L") and isinstance(value, dict):
            card[key] = {**card[key], **value}
        else:
            card[key] = value
    return card


@pytest.mark.parametrize(
    "card, message",
    [
        (_with(input="pixels"), "input 'pixels'"),
        (_with(input_size=256), "has shape"),
        (_with(layout="NHWC"), "has shape"),
        (_with(S={"output": "maps"}), "S output 'maps'"),
        (_with(L={"output": "heatmaps"}), "L asks for channel"),
        (_with(S={"channels": list(range(30, 48))}), "S asks for channel 47"),
        (_with(S={"channels": [10**30] * K}), "asks for channel"),
        (_with(output_layout="NHWC"), "asks for channel"),
    ],
)
def test_card_that_does_not_fit_its_network(net, card, message):
    parsed = NetworkCard.from_dict(card, K, P)
    model = open_plugin_model(net, parsed.layout)
    with pytest.raises(UsageError, match=message):
        parsed.check_model(model.inputs, model.outputs, "net.onnx")


def test_the_good_card_fits(net):
    parsed = NetworkCard.from_dict(_card_dict(), K, P)
    model = open_plugin_model(net, parsed.layout)
    parsed.check_model(model.inputs, model.outputs, "net.onnx")


@pytest.mark.parametrize(
    "card, message",
    [
        (_with(S={"channels": [-1] * K}), ">= 0"),
        (_with(input_size=10**9), "input_size"),
        (_with(input_size=float("inf")), "bad field"),
        (_with(input_size=2), "input_size"),
        (_with(mean=[float("nan")] * 3), "finite"),
        (_with(S=[1, 2]), "bad field"),
        (_with(S={"output": "heatmaps", "channels": "abc"}), "bad field"),
    ],
)
def test_card_values_are_bounded(card, message):
    with pytest.raises(UsageError, match=message):
        NetworkCard.from_dict(card, K, P)


def test_detect_reports_a_misfit_card_in_one_line(net, tmp_path, image_dir, default_models):
    card = tmp_path / "card.json"
    card.write_text(json.dumps(_with(S={"output": "nope"})))
    res = runner.invoke(
        app,
        ["detect", str(image_dir), "--out", str(tmp_path / "w"), "--body-net", str(net)]
        + ["--body-card", str(card), "-q"],
    )
    assert res.exit_code == 2 and res.output.count("\n") == 1, res.output
    assert "does not fit" in res.output and not (tmp_path / "w").exists()
    card.write_text("[" * 100000)
    res = runner.invoke(
        app,
        ["detect", str(image_dir), "--out", str(tmp_path / "w"), "--body-net", str(net)]
        + ["--body-card", str(card), "-q"],
    )
    assert res.exit_code == 2 and res.output.count("\n") == 1, res.output
