"""`monocap detect` end to end on fake networks: records, resume, debug-vis, exit codes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.detect import networks
from monocap.detect.networks import DefaultNetworks
from monocap.io.npz import read_npz

from . import fakes

W, H = 320, 400
CENTRES = [(160, 210), (163, 212), (166, 214), None, (150, 205), (152, 206)]


@pytest.fixture
def frames(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for i, c in enumerate(CENTRES):
        cv2.imwrite(str(d / f"{i:03d}.png"), fakes.scene(W, H, c))
    return d


@pytest.fixture
def fake_open(monkeypatch):
    monkeypatch.setattr(DefaultNetworks, "open", staticmethod(lambda d=None: fakes.fake_networks()))
    monkeypatch.setattr(networks, "default_model_ids", lambda d=None: {"fake": "fake:0"})


def _detect(*args: str):
    return CliRunner().invoke(app, ["detect", *args, "--quiet"])


def test_detect_writes_one_record_per_frame_and_resumes_identically(
    frames, tmp_path, fake_open
) -> None:
    work = tmp_path / "work"
    res = _detect(str(frames), "--out", str(work))
    assert res.exit_code == 0, res.output
    files = sorted((work / "detect").glob("*.npz"))
    assert [f.name for f in files] == [f"{i:06d}.npz" for i in range(len(CENTRES))]
    recs = [read_npz(f) for f in files]
    assert [float(r["presence"]) > 0 for r in recs] == [c is not None for c in CENTRES]
    assert int(recs[1]["body_source"]) == 2 and int(recs[4]["body_source"]) == 1
    before = {f.name: f.read_bytes() for f in files}
    for i in (1, 2, 5):  # tracked frames: redoing them must resume from the stored state
        (work / "detect" / f"{i:06d}.npz").unlink()
    assert _detect(str(frames), "--out", str(work)).exit_code == 0
    after = {f.name: f.read_bytes() for f in sorted((work / "detect").glob("*.npz"))}
    assert after == before


def test_debug_vis_writes_overlays(frames, tmp_path, fake_open) -> None:
    work = tmp_path / "work"
    res = _detect(str(frames), "--out", str(work), "--debug-vis", "--end", "2")
    assert res.exit_code == 0, res.output
    pngs = sorted((work / "detect" / "vis").glob("*.png"))
    assert [p.name for p in pngs] == ["000000.png", "000001.png"]
    img = cv2.imread(str(pngs[0]))
    assert img.shape == (H, W, 3)
    plain = fakes.scene(W, H, CENTRES[0])
    assert (np.abs(img.astype(int) - plain).sum(axis=2) > 0).sum() > 200  # something drawn


def test_plugin_net_needs_its_card(frames, tmp_path, fake_open) -> None:
    net = tmp_path / "net.onnx"
    net.write_bytes(b"not a network")
    res = _detect(str(frames), "--out", str(tmp_path / "w"), "--body-net", str(net))
    assert res.exit_code == 2
    assert "--body-net and --body-card go together" in res.output


def test_bad_plugin_file_is_a_user_error(frames, tmp_path, fake_open) -> None:
    from .test_card import _card_dict

    net, card = tmp_path / "net.onnx", tmp_path / "card.json"
    net.write_bytes(b"not a network")
    card.write_text(__import__("json").dumps(_card_dict()))
    res = _detect(
        str(frames), "--out", str(tmp_path / "w"), "--body-net", str(net), "--body-card", str(card)
    )
    assert res.exit_code == 10


def test_missing_models_exit_9(frames, tmp_path, monkeypatch) -> None:
    from monocap.errors import ModelsMissing

    def missing(d=None):
        raise ModelsMissing("run `monocap models fetch` first")

    monkeypatch.setattr(DefaultNetworks, "open", staticmethod(missing))
    res = _detect(str(frames), "--out", str(tmp_path / "w"))
    assert res.exit_code == 9
    assert "models fetch" in res.output
