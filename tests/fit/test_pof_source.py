"""POF sources of the fit (--pof-source): the fusion rule and the lifter's window of frames."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from human import detect_record, random_pose

from monocap.camera import Intrinsics
from monocap.fit import synthetic
from monocap.fit.frame import FitSettings
from monocap.fit.measurements import Measurements, Orientations, from_detect
from monocap.fit.pof_source import (
    DEFAULT_POF_SOURCE,
    MEDIAPIPE_PARTS,
    POF_SOURCES,
    WindowLifter,
    apply_source,
    fuse,
    load_lifter,
    mask_outside,
    window_inputs,
)
from monocap.fit.pose_prior import prior_digest
from monocap.fit.stage import FitStage, SequenceShape
from monocap.io.sources import open_source
from monocap.io.workdir import SCHEMA_VERSION, WorkDir
from monocap.lift import normalise as nz
from monocap.stage import StageContext


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_fusing_equals_the_sum_of_both_terms():
    rng = np.random.default_rng(0)
    a = Orientations(_unit(rng.normal(size=(17, 3))), rng.uniform(0.1, 1, 17))
    b = Orientations(_unit(rng.normal(size=(17, 3))), rng.uniform(0.1, 1, 17))
    f = fuse(a, b)
    # For every model direction P the two terms and the fused one differ by a constant.
    diffs = []
    for _ in range(5):
        p = _unit(rng.normal(size=(17, 3)))
        two = a.conf * (1 - np.sum(a.dirs * p, 1)) + b.conf * (1 - np.sum(b.dirs * p, 1))
        one = f.conf * (1 - np.sum(f.dirs * p, 1))
        diffs.append(two - one)
    np.testing.assert_allclose(np.ptp(np.array(diffs), axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(f.dirs, axis=1), 1.0)
    # Agreeing sources add their confidences; a missing row leaves the other.
    same = fuse(a, Orientations(a.dirs.copy(), a.conf.copy()))
    np.testing.assert_allclose(same.conf, 2 * a.conf)
    holes = Orientations(np.where(np.arange(17)[:, None] == 3, np.nan, b.dirs), b.conf)
    got = fuse(a, holes)
    np.testing.assert_allclose(got.dirs[3], a.dirs[3])
    assert fuse(None, b) is b and fuse(a, None) is a


def test_apply_source_picks_the_body_directions():
    rng = np.random.default_rng(1)
    mp = Orientations(_unit(rng.normal(size=(17, 3))), np.ones(17))
    lift = Orientations(_unit(rng.normal(size=(17, 3))), np.full(17, 0.5))
    hand = Orientations(_unit(rng.normal(size=(20, 3))), np.ones(20))
    meas = Measurements({}, {"body": mp, "L_hand": hand})
    assert apply_source(meas, lift, "mediapipe") is meas
    only = apply_source(meas, lift, "lifter", mediapipe_parts=())
    assert only.pofs["body"] is lift and only.pofs["L_hand"] is hand
    both = apply_source(meas, lift, "both", mediapipe_parts=())
    np.testing.assert_allclose(both.pofs["body"].dirs, fuse(mp, lift).dirs)
    assert "body" not in apply_source(meas, None, "lifter").pofs
    # The head's tilt (MEDIAPIPE_PARTS) comes from MediaPipe, the rest from the lifter.
    head = list(MEDIAPIPE_PARTS)
    rest = [p for p in range(17) if p not in head]
    mixed = apply_source(meas, lift, "lifter").pofs["body"]
    np.testing.assert_allclose(mixed.dirs[head], mp.dirs[head])
    np.testing.assert_allclose(mixed.conf[head], mp.conf[head])
    np.testing.assert_allclose(mixed.dirs[rest], lift.dirs[rest])
    np.testing.assert_allclose(mixed.conf[rest], lift.conf[rest])
    fused = apply_source(meas, lift, "both").pofs["body"]
    np.testing.assert_allclose(fused.dirs[head], mp.dirs[head])
    np.testing.assert_allclose(fused.dirs[rest], fuse(mp, lift).dirs[rest])
    # Where MediaPipe has no head direction the lifter's stays.
    no_head = Orientations(mp.dirs, np.where(np.isin(np.arange(17), head), 0.0, 1.0))
    kept = apply_source(Measurements({}, {"body": no_head}), lift, "lifter").pofs["body"]
    assert kept is lift
    assert apply_source(Measurements({}, {}), lift, "lifter").pofs["body"] is lift
    assert set(POF_SOURCES) == {"lifter", "mediapipe", "both"}
    with pytest.raises(ValueError):
        FitSettings(pof_source="openpose")


def test_window_inputs_mask_missing_frames():
    rec = {
        "body_xy": np.ones((18, 2), np.float32),
        "body_conf": np.ones(18, np.float32),
        "feet_xy": np.ones((2, 3, 2), np.float32),
        "feet_conf": np.ones((2, 3), np.float32),
    }
    broken = [{**rec, "body_xy": np.ones((5, 2))}, {**rec, "feet_conf": np.array(["x"] * 6)}]
    uv, conf = window_inputs([None, rec, {"body_xy": rec["body_xy"]}, *broken])
    assert uv.shape == (5, nz.N_KEYPOINTS, 2)
    assert np.isnan(uv[0]).all() and not conf[0].any() and not conf[2:].any()
    assert conf[1].all() and np.isfinite(uv[1]).all()


def test_mask_outside_drops_keypoints_beyond_the_border():
    uv = np.array([[[10.0, 10.0], [-1.0, 5.0], [319.5, 239.5], [320.0, 5.0], [5.0, 240.0]]])
    conf = np.full((1, 5), 0.9)
    np.testing.assert_array_equal(mask_outside(uv, conf, (320, 240)), [[0.9, 0, 0.9, 0, 0]])
    uv[0, 0] = np.nan
    assert mask_outside(uv, conf, (320, 240))[0, 0] == 0.0
    np.testing.assert_array_equal(mask_outside(uv, conf, None), conf)


CAMERA = Intrinsics(400.0, 400.0, 160.0, 120.0, "test")


@pytest.fixture()
def work(tmp_path, human, km):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(12):
        cv2.imwrite(str(frames / f"{i:03d}.png"), np.zeros((240, 320, 3), np.uint8))
    wd = WorkDir(tmp_path / "work")
    src = open_source(str(frames))
    wd.init(src.info, CAMERA, {"start": 0, "end": None, "step": 1})
    wd.stage_dir("detect").mkdir(parents=True)
    truth = random_pose(human, 3, scale=0.2, depth=4.0)
    intr = (CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)
    for i in range(12):
        meas = synthetic.synthetic_measurements(km, truth, intr, np.random.default_rng(i))
        wd.write_frame(
            "detect",
            i,
            {**detect_record(meas), "fingerprint": f"det{i}", "schema_version": SCHEMA_VERSION},
        )
    return wd


def test_window_enters_the_fingerprint_and_the_measurements(work, km):
    ctx = StageContext(work, work.read_meta())
    shape = SequenceShape(np.zeros(km.model.n_shape), "test")
    both = FitStage(km, "human", shape, FitSettings(pof_source="both"))
    mp = FitStage(km, "human", shape, FitSettings(pof_source="mediapipe"))
    half = both.lifter.lifter.window // 2
    assert half >= 1
    fp_both, fp_mp = both.input_fingerprint(ctx, 5), mp.input_fingerprint(ctx, 5)
    assert "lifter_digest" in both.settings() and "lifter_digest" not in mp.settings()
    # Every frame of the window is recorded as an input of frame 6, cached or not.
    ctx.reads.clear()
    both.input_fingerprint(ctx, 6)
    assert {("detect", j) for j in range(6 - half, 7 + half)} <= set(ctx.reads)
    rec = work.read_frame("detect", 5 + half)
    work.write_frame("detect", 5 + half, {**rec, "fingerprint": "changed"})
    fresh = FitStage(km, "human", shape, FitSettings(pof_source="both"))
    assert fresh.input_fingerprint(ctx, 5) != fp_both
    default = FitStage(km, "human", shape, FitSettings())
    assert (default.lifter is None) == (DEFAULT_POF_SOURCE == "mediapipe")
    assert mp.input_fingerprint(ctx, 5) == fp_mp
    # The lifter's directions replace MediaPipe's for "lifter"; its ends are masked.
    meas = from_detect(work.read_frame("detect", 0))
    lifted = both.lifter.orientations(ctx, 0)
    assert lifted is not None and lifted.dirs.shape == (17, 3)
    np.testing.assert_allclose(np.linalg.norm(lifted.dirs, axis=1), 1.0, atol=1e-6)
    assert apply_source(meas, lifted, "lifter", mediapipe_parts=()).pofs["body"] is lifted


def test_the_shipped_prior_files_enter_the_fit_settings(km):
    shape = SequenceShape(np.zeros(km.model.n_shape), "test")
    anatomical = FitStage(km, "human", shape, FitSettings(pose_prior="anatomical"))
    learned = FitStage(km, "human", shape, FitSettings(pose_prior="learned"))
    assert "prior_digest" not in anatomical.settings()
    digest = learned.settings()["prior_digest"]
    assert digest == prior_digest("learned") and len(digest) == 16
    int(digest, 16)


def test_frames_lifted_in_order_equal_each_window_lifted_alone(work):
    ctx = StageContext(work, work.read_meta())
    lifter = load_lifter()
    in_order = WindowLifter(lifter, 0.5)
    calls = []
    run = lifter.run

    def counted(window, log_scale):
        calls.append(len(window))
        return run(window, log_scale)

    lifter.run = counted
    try:
        got = [in_order.orientations(ctx, i) for i in range(12)]
    finally:
        del lifter.run
    assert len(calls) < 12 and max(calls) > 1  # lifted ahead, several windows per call
    cam = CAMERA
    for i, o in enumerate(got):
        alone = WindowLifter(lifter, 0.5)
        records = [
            None if j is None else work.read_frame("detect", j) for j in alone.neighbours(ctx, i)
        ]
        uv, conf = window_inputs(records)
        ref = lifter.lift(uv, mask_outside(uv, conf, (320, 240)), (cam.fx, cam.fy, cam.cx, cam.cy))
        assert o is not None and ref is not None
        assert o.dirs.tobytes() == ref.directions.tobytes()
        assert o.conf.tobytes() == (ref.confidence * 0.5).tobytes()
