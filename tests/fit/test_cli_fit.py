"""``monocap fit WORK`` end to end on a work directory of synthetic detections."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from human import detect_record, make_human, random_pose
from typer.testing import CliRunner

from monocap.body import save_body_model
from monocap.camera import Intrinsics
from monocap.cli.app import app
from monocap.fit import synthetic
from monocap.fit.measurements import from_detect
from monocap.fit.model import KeypointModel
from monocap.io.npz import read_npz, write_npz
from monocap.io.sources import open_source
from monocap.io.workdir import SCHEMA_VERSION, WorkDir

runner = CliRunner()
N_FRAMES = 6
CAMERA = Intrinsics(400.0, 400.0, 160.0, 120.0, "test")


def _truths(model):
    base = random_pose(model, 3, scale=0.2, depth=4.0)
    rng = np.random.default_rng(0)
    out = []
    for i in range(N_FRAMES):
        theta = base.theta + 0.01 * i * rng.normal(size=base.theta.shape)
        out.append(base.replace(theta=theta, t=base.t + np.array([0.02 * i, 0.0, 0.0])))
    return out


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("fitcli")
    model = make_human()
    model_path = root / "human.npz"
    save_body_model(model, model_path)
    frames = root / "frames"
    frames.mkdir()
    for i in range(N_FRAMES):
        cv2.imwrite(str(frames / f"{i:03d}.png"), np.zeros((240, 320, 3), np.uint8))
    km = KeypointModel(model)
    truths = _truths(model)
    records = []
    for i, truth in enumerate(truths):
        intr = (CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)
        meas = synthetic.synthetic_measurements(
            km, truth, intr, np.random.default_rng(i), noise_px=0.5, noise_deg=2.0
        )
        records.append(detect_record(meas))
    return {
        "root": root,
        "model": model_path,
        "frames": frames,
        "truths": truths,
        "records": records,
        "km": km,
    }


def _work(
    setup, tmp_path: Path, drop: tuple[int, ...] = (), no_person: tuple[int, ...] = ()
) -> Path:
    work = WorkDir(tmp_path / "work")
    src = open_source(str(setup["frames"]))
    work.init(src.info, CAMERA, {"start": 0, "end": None, "step": 1})
    work.stage_dir("detect").mkdir(parents=True)
    for i, rec in enumerate(setup["records"]):
        if i in drop:
            continue
        rec = dict(rec)
        if i in no_person:
            rec = {k: (np.zeros_like(v) if k.endswith("conf") else v) for k, v in rec.items()}
        work.write_frame(
            "detect",
            i,
            {
                **rec,
                "fingerprint": f"det{i}",
                "schema_version": SCHEMA_VERSION,
                "frame_index": i,
                "stage": "detect",
            },
        )
    return work.root


def _fit(work: Path, model: Path, *extra: str):
    # The synthetic detections carry near-exact POFs of the small test model, which the
    # lifter (trained on the default model's keypoints) can only blur: test_pof_source.py
    # tests the lifter's path.
    return runner.invoke(
        app,
        ["fit", str(work), "--model", str(model), "--quiet", "--pof-source", "mediapipe", *extra],
    )


def test_fit_writes_every_frame_and_resumes(setup, tmp_path):
    work = _work(setup, tmp_path)
    res = _fit(work, setup["model"])
    assert res.exit_code == 0, res.output
    assert (work / "fit" / "shape.npz").is_file()
    km = setup["km"]
    for i, truth in enumerate(setup["truths"]):
        out = read_npz(work / "fit" / f"{i:06d}.npz")
        assert out["theta"].shape == (km.model.n_joints, 3) and out["theta"].dtype == np.float32
        assert bool(out["converged"])
        assert bool(out["warm_start"]) == (i > 0)
        assert out["joints"].shape == (km.model.n_joints, 3)
        assert out["keypoints"].shape == (96, 3)
        assert list(out["reproj_groups"]) == list(km.groups)
        assert np.nanmax(out["reproj_px"]) < 5.0
        assert "body_pof" in list(out["term_names"])
        np.testing.assert_allclose(out["camera"], [400.0, 400.0, 160.0, 120.0])
        a, b = km.joints(truth), out["joints"]
        assert np.linalg.norm((a - a[0]) - (b - b[0]), axis=1).mean() < 0.03
    before = {p.name: p.read_bytes() for p in (work / "fit").iterdir()}
    res = runner.invoke(
        app, ["fit", str(work), "--model", str(setup["model"]), "--pof-source", "mediapipe"]
    )
    assert res.exit_code == 0 and "0 computed, 6 already done" in res.output
    assert {p.name: p.read_bytes() for p in (work / "fit").iterdir()} == before


def test_given_shape_is_used_and_changes_fingerprints(setup, tmp_path):
    work = _work(setup, tmp_path)
    other = tmp_path / "other_shape.npz"
    write_npz(other, {"phi": np.array([0.5, 0.0, 0.0, 0.0], np.float32)})
    res = _fit(work, setup["model"], "--shape", str(other))
    assert res.exit_code == 0, res.output
    shape = read_npz(work / "fit" / "shape.npz")
    assert str(shape["origin"]).startswith("--shape")
    np.testing.assert_allclose(read_npz(work / "fit" / "000003.npz")["phi"], [0.5, 0, 0, 0])
    write_npz(other, {"phi": np.array([0.2, 0.0, 0.0, 0.0], np.float32)})
    res = runner.invoke(
        app,
        ["fit", str(work), "--model", str(setup["model"]), "--shape", str(other)]
        + ["--pof-source", "mediapipe"],
    )
    assert "6 computed, 0 already done" in res.output


def test_bad_shape_file_and_missing_detections(setup, tmp_path):
    work = _work(setup, tmp_path)
    bad = tmp_path / "bad.npz"
    write_npz(bad, {"phi": np.zeros(7, np.float32)})
    res = _fit(work, setup["model"], "--shape", str(bad))
    assert res.exit_code == 10 and "shape" in res.output
    empty = _work(setup, tmp_path / "e", drop=tuple(range(N_FRAMES)))
    res = _fit(empty, setup["model"])
    assert res.exit_code == 11 and "monocap detect" in res.output
    res = _fit(work, setup["model"], "--shape-frames", "0")
    assert res.exit_code == 2


def test_frames_without_person_or_detection_fail_alone(setup, tmp_path):
    work = _work(setup, tmp_path, drop=(2,), no_person=(4,))
    res = runner.invoke(
        app, ["fit", str(work), "--model", str(setup["model"]), "--pof-source", "mediapipe"]
    )
    assert res.exit_code == 0, res.output
    assert "4 computed" in res.output and "2 failed" in res.output
    assert (work / "fit" / "000002.failed.json").is_file()
    assert "no person" in (work / "fit" / "000004.failed.json").read_text()
    # The frame after a failure starts cold.
    assert not bool(read_npz(work / "fit" / "000005.npz")["warm_start"])
    assert bool(read_npz(work / "fit" / "000001.npz")["warm_start"])


def test_shards_start_cold_and_weak_projection(setup, tmp_path):
    work = _work(setup, tmp_path)
    res = _fit(work, setup["model"], "--shard", "2/2", "--projection", "weak")
    assert res.exit_code == 0, res.output
    done = sorted(p.name for p in (work / "fit").glob("0*.npz"))
    assert done == ["000003.npz", "000004.npz", "000005.npz"]
    first = read_npz(work / "fit" / "000003.npz")
    assert not bool(first["warm_start"]) and str(first["projection"]) == "weak"
    assert bool(read_npz(work / "fit" / "000004.npz")["warm_start"])


def test_detect_loader_round_trip(setup):
    meas = from_detect(setup["records"][0])
    assert set(meas.keypoints) == {"body", "L_hand", "R_hand", "L_foot", "R_foot", "face"}
    assert set(meas.pofs) == {"body", "L_hand", "R_hand"}
    assert meas.keypoints["R_foot"].uv.shape == (3, 2)


def test_upper_body_option_and_force_reestimates_shape(setup, tmp_path):
    work = _work(setup, tmp_path)
    res = _fit(work, setup["model"], "--upper-body", "on", "--shape-frames", "2")
    assert res.exit_code == 0, res.output
    out = read_npz(work / "fit" / "000002.npz")
    assert bool(out["upper_body_only"])
    assert list(read_npz(work / "fit" / "shape.npz")["frames"]) == [0, 3]
    res = _fit(work, setup["model"], "--force", "--shape-frames", "3", "--upper-body", "off")
    assert res.exit_code == 0, res.output
    assert list(read_npz(work / "fit" / "shape.npz")["frames"]) == [0, 2, 4]
    assert not bool(read_npz(work / "fit" / "000002.npz")["upper_body_only"])


def test_height_option_sets_the_stature_and_reestimates_the_shape(setup, tmp_path):
    from monocap.fit.stage import stature_text

    work = _work(setup, tmp_path)
    assert _fit(work, setup["model"]).exit_code == 0
    first = read_npz(work / "fit" / "shape.npz")
    assert np.isnan(first["height_m"]) and 1.0 < float(first["stature_m"]) < 2.2
    assert "estimated" in stature_text(work)
    res = _fit(work, setup["model"], "--height", "1.52")
    assert res.exit_code == 0, res.output
    shape = read_npz(work / "fit" / "shape.npz")
    assert float(shape["height_m"]) == 1.52 and abs(float(shape["stature_m"]) - 1.52) < 1e-3
    assert stature_text(work) == "1.52 m (--height 1.52)"
    assert _fit(work, setup["model"], "--height", "7").exit_code == 2
