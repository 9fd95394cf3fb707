"""Plug-in cards and networks, body model files and the models folder, broken."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from monocap.detect.card import NetworkCard
from monocap.errors import UsageError

from .fuzzlib import (
    BAD_VALUES,
    assert_clean_failure,
    broken_bytes,
    invoke,
    json_mutants,
    snapshot,
)

K, P = 18, 17
GOOD_CARD = {
    "input": "image",
    "input_size": 368,
    "layout": "NCHW",
    "color": "RGB",
    "mean": [128, 128, 128],
    "std": [256, 256, 256],
    "S": {"output": "heatmaps", "channels": list(range(1, K + 1))},
    "L": {"output": "pofs", "channels": list(range(3 * P))},
    "output_layout": "NCHW",
}


def test_card_fields(tmp_path: Path):
    path = tmp_path / "card.json"
    small = {**GOOD_CARD, "S": {"output": "heatmaps", "channels": [1, 2]}}
    cases = [(w, json.dumps(c)) for w, c in json_mutants(GOOD_CARD, per_leaf=len(BAD_VALUES))]
    cases += [(w, json.dumps(c)) for w, c in json_mutants(small)]
    cases += [(w, d.decode("latin-1")) for w, d in broken_bytes(json.dumps(GOOD_CARD).encode())]
    cases += [
        ("deep", "[" * 50000),
        ("NaN std", json.dumps({**GOOD_CARD, "std": [float("nan")] * 3})),
    ]
    accepted = []
    for what, text in cases:
        path.write_text(text, encoding="latin-1")
        try:
            card = NetworkCard.load(path, K, P)
        except UsageError:
            continue
        accepted.append(what)
        assert 8 <= card.input_size <= 4096 and min(card.s_channels + card.l_channels) >= 0
    assert len(accepted) < len(cases) // 4, accepted


def test_networks_that_are_no_networks(tmp_path: Path, toy_work: Path):
    frames = toy_work.parent / "frames"
    card = tmp_path / "card.json"
    card.write_text(json.dumps(GOOD_CARD))
    net = tmp_path / "net.onnx"
    for what, data in broken_bytes(b"\x08\x07\x12\x04onnx" + bytes(200)):
        net.write_bytes(data)
        res = invoke(
            "detect", frames, "--out", tmp_path / "w", "--body-net", net, "--body-card", card
        )
        assert_clean_failure(res, 10, "network"), what
        assert not (tmp_path / "w").exists()
    res = invoke("detect", frames, "--out", tmp_path / "w", "--body-net", tmp_path / "no.onnx")
    assert_clean_failure(res, 2, "go together")
    res = invoke(
        "detect",
        frames,
        "--out",
        tmp_path / "w",
        "--body-net",
        tmp_path / "no.onnx",
        "--body-card",
        card,
    )
    assert_clean_failure(res, 3)


def test_body_model_files(tmp_path: Path, fit_work: Path):
    from monocap.body import load_body_model
    from monocap.body.modelfile import save_body_model

    good = tmp_path / "good.npz"
    save_body_model(load_body_model(), good)
    data = good.read_bytes()
    bad = tmp_path / "model.npz"
    before = snapshot(fit_work)
    for what, blob in list(broken_bytes(data))[::2]:
        bad.write_bytes(blob)
        res = invoke("export", fit_work, "--to", tmp_path / "x.json", "--model", bad, "-q")
        assert_clean_failure(res, 10, "model"), what
    res = invoke("export", fit_work, "--to", tmp_path / "x.json", "--model", tmp_path / "no.npz")
    assert_clean_failure(res, 3)
    assert snapshot(fit_work) == before and not (tmp_path / "x.json").exists()


def test_garbage_npz_is_not_called_a_pickle(tmp_path: Path):
    from monocap.io.npz import read_npz

    path = tmp_path / "g.npz"
    for _, data in broken_bytes(b"PK\x03\x04" + bytes(100)):
        path.write_bytes(data)
        with pytest.raises(ValueError) as info:
            read_npz(path)
        assert "pickle" not in str(info.value)


@pytest.fixture
def models_copy(default_models: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "models"
    shutil.copytree(default_models, folder, ignore=shutil.ignore_patterns(".*"))
    return folder


def test_models_folder(models_copy: Path):
    assert invoke("models", "list", "--models-dir", models_copy).exit_code == 0
    manifest = models_copy / "manifest.json"
    good = manifest.read_bytes()
    for what, data in broken_bytes(good):
        manifest.write_bytes(data)
        assert_clean_failure(invoke("models", "list", "--models-dir", models_copy), 10), what
    manifest.write_bytes(good)
    victim = next(p for p in sorted(models_copy.glob("*.onnx")))
    blob = victim.read_bytes()
    victim.write_bytes(blob[: len(blob) // 2])
    assert_clean_failure(invoke("models", "list", "--models-dir", models_copy), 10, "corrupt")
    victim.unlink()
    assert_clean_failure(invoke("models", "list", "--models-dir", models_copy), 9, "missing")
    victim.write_bytes(blob)
    assert invoke("models", "list", "--models-dir", models_copy).exit_code == 0


def test_fetched_models_are_readable_by_others(tmp_path: Path):
    from monocap.nets.store import write_atomic

    write_atomic(tmp_path / "m.onnx", b"x")
    assert (tmp_path / "m.onnx").stat().st_mode & 0o777 == 0o644


def test_shape_file_values_are_checked():
    from monocap.fit.shape import check_phi

    for bad in (np.full(30, 1e30), np.full(30, np.nan), np.zeros(29)):
        with pytest.raises(ValueError):
            check_phi(bad, 30, "x")
