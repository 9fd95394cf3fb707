"""The shipped lifter network loads and answers in its documented format (docs/lifter.md)."""

from __future__ import annotations

import numpy as np
import pytest

from monocap.body import BodyParams, load_body_model, point_set, points_forward
from monocap.errors import BadModelFile
from monocap.lift import Lifter, default_path
from monocap.lift import normalise as nz
from monocap.lift.runtime import FORMAT, INPUTS, OUTPUTS


@pytest.fixture(scope="module")
def lifter() -> Lifter:
    return Lifter()


def _seen_person(turn_deg: float) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The default body model standing 4 m in front of a 640x360 camera, turned about the
    vertical: its 24 keypoints (K, 3) metres, camera axes, and the intrinsics."""
    model = load_body_model()
    params = BodyParams.zeros(model)
    a = np.radians(turn_deg)
    params = params.replace(theta=params.theta.copy(), t=np.array([0.3, 0.1, 4.0]))
    params.theta[0] = [0.0, a, 0.0]
    pts = points_forward(model, params, point_set(model, ("body", "L_foot", "R_foot")))
    return pts, (500.0, 500.0, 320.0, 180.0)


def _project(points: np.ndarray, intr) -> np.ndarray:
    fx, fy, cx, cy = intr
    return np.stack(
        [fx * points[:, 0] / points[:, 2] + cx, fy * points[:, 1] / points[:, 2] + cy], -1
    )


def test_shipped_network_has_the_documented_format(lifter):
    assert default_path().is_file()
    assert default_path().stat().st_size <= 10_000_000
    meta = lifter.session.get_modelmeta().custom_metadata_map
    assert meta["format"] == FORMAT
    assert tuple(i.name for i in lifter.session.get_inputs()) == INPUTS
    assert tuple(o.name for o in lifter.session.get_outputs()) == OUTPUTS
    assert lifter.window % 2 == 1 and len(lifter.offsets) == lifter.window
    for key in ("training_data", "split", "seed", "command"):
        assert key in lifter.provenance
    n = 3
    out = lifter.run(
        np.zeros((n, lifter.window, nz.N_KEYPOINTS, 3), np.float32), np.zeros((n, 1), np.float32)
    )
    assert out["directions"].shape == (n, nz.N_PARTS, 3)
    assert out["confidence"].shape == (n, nz.N_PARTS)
    assert out["keypoints"].shape == (n, nz.N_KEYPOINTS, 3)
    np.testing.assert_allclose(np.linalg.norm(out["directions"], axis=-1), 1.0, atol=1e-4)
    assert np.all((out["confidence"] >= 0) & (out["confidence"] <= 1))


@pytest.mark.parametrize("turn", [0.0, 120.0])
def test_lifts_a_standing_person(lifter, turn):
    pts, intr = _seen_person(turn)
    uv = np.repeat(_project(pts, intr)[None], lifter.window, axis=0)
    conf = np.ones(uv.shape[:2])
    conf[:, [19, 22]] = 0.0  # the detector has no small toes
    got = lifter.lift(uv, conf, intr)
    assert got is not None
    truth = nz.part_directions(pts)
    angle = np.degrees(np.arccos(np.clip(np.sum(got.directions * truth, axis=1), -1, 1)))
    # A trained network puts a plainly seen standing person's parts within a few tens of
    # degrees (the shipped one: see docs/lifter.md); an untrained one is off by ~60-90.
    assert np.median(angle) < 25.0, angle.round(1)
    err = np.linalg.norm(got.keypoints - nz.root_relative(pts), axis=1)
    assert np.median(err) < 0.15
    assert got.confidence.shape == (nz.N_PARTS,)


def test_window_too_empty_and_bad_files(lifter, tmp_path):
    empty = np.full((lifter.window, nz.N_KEYPOINTS, 2), np.nan)
    assert lifter.lift(empty, np.zeros(empty.shape[:2]), (1.0, 1.0, 0.0, 0.0)) is None
    with pytest.raises(ValueError):
        lifter.lift(np.zeros((2, 24, 2)), np.ones((2, 24)), (1.0, 1.0, 0.0, 0.0))
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a network")
    with pytest.raises(BadModelFile):
        Lifter(bad)
    with pytest.raises(BadModelFile):
        Lifter(tmp_path / "absent.onnx")
