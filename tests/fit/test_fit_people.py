"""``monocap fit`` on detections of several people: one shape and one fit per track."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from human import detect_record, make_human, random_pose, root_relative_errors
from typer.testing import CliRunner

from monocap.body import save_body_model
from monocap.body.model import BodyParams
from monocap.camera import Intrinsics
from monocap.cli.app import app
from monocap.detect.people import Lost, pack
from monocap.detect.record import FrameDetection
from monocap.fit import synthetic
from monocap.fit.model import KeypointModel
from monocap.io.npz import read_npz
from monocap.io.sources import open_source
from monocap.io.workdir import SCHEMA_VERSION, WorkDir
from monocap.track.records import fit_person, fit_persons

runner = CliRunner()
N_FRAMES = 6
CAMERA = Intrinsics(400.0, 400.0, 320.0, 240.0, "test")
# Track 3 stands left and near, track 7 right and further, each of its own shape; track 9
# is a false detection seen in two frames only.
PEOPLE = {3: ((-1.0, 0.1, 4.0), (0.0, 1.2, 0.0, 0.0)), 7: ((1.0, 0.1, 5.0), (0.0, -1.2, 0.0, 0.0))}
SHORT = 9


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("fitpeople")
    model = make_human()
    model_path = root / "human.npz"
    save_body_model(model, model_path)
    frames = root / "frames"
    frames.mkdir()
    for i in range(N_FRAMES):
        cv2.imwrite(str(frames / f"{i:03d}.png"), np.zeros((480, 640, 3), np.uint8))
    km = KeypointModel(model)
    intr = (CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)
    truths: dict[int, list] = {}
    for pid, (t, phi) in PEOPLE.items():
        base = random_pose(model, pid, scale=0.2, depth=t[2], phi=np.asarray(phi))
        base = base.replace(t=np.asarray(t))
        truths[pid] = [
            base.replace(t=base.t + np.array([0.02 * i, 0.0, 0.0])) for i in range(N_FRAMES)
        ]
    empty = FrameDetection.empty(people=2).to_record()
    records = []
    for i in range(N_FRAMES):
        people = []
        for pid in sorted(PEOPLE):
            meas = synthetic.synthetic_measurements(
                km, truths[pid][i], intr, np.random.default_rng(10 * i + pid), 0.5, 2.0
            )
            people.append((pid, {**empty, **detect_record(meas), "presence": np.float32(0.9)}))
        if i < 2:  # a small blob far up in the image
            ghost = {k: np.asarray(v).copy() for k, v in people[0][1].items()}
            for f in ("body_xy", "L_hand_xy", "R_hand_xy", "feet_xy", "face_xy"):
                ghost[f] = (ghost[f] * 0.1 + np.float32([560, 20])).astype(np.float32)
            people.append((SHORT, ghost))
        records.append(pack(people, empty, Lost.none(), 10))
    return {"model": model_path, "frames": frames, "truths": truths, "records": records, "km": km}


def _work(setup, tmp_path: Path) -> Path:
    work = WorkDir(tmp_path / "work")
    work.init(open_source(str(setup["frames"])).info, CAMERA, {"start": 0, "end": None, "step": 1})
    work.stage_dir("detect").mkdir(parents=True)
    for i, rec in enumerate(setup["records"]):
        head = {"fingerprint": f"det{i}", "schema_version": SCHEMA_VERSION, "frame_index": i}
        work.write_frame("detect", i, {**rec, **head, "stage": "detect"})
    return work.root


def _fit(work: Path, model: Path):
    return runner.invoke(
        app, ["fit", str(work), "--model", str(model), "--quiet", "--pof-source", "mediapipe"]
    )


def test_every_track_gets_its_own_shape_and_fit(setup, tmp_path):
    work = _work(setup, tmp_path)
    res = _fit(work, setup["model"])
    assert res.exit_code == 0, res.output
    assert not (work / "fit" / "shape.npz").exists()
    shapes = {pid: read_npz(work / "fit" / f"shape_{pid}.npz")["phi"] for pid in PEOPLE}
    assert not (work / "fit" / f"shape_{SHORT}.npz").exists()
    # Each shape has its own person's limb proportion (phi[1]; the overall size trades
    # against depth in one view), not the other's.
    assert shapes[3][1] > shapes[7][1] + 0.5, shapes
    km = setup["km"]
    for i in range(N_FRAMES):
        rec = read_npz(work / "fit" / f"{i:06d}.npz")
        assert rec["person_ids"].tolist() == sorted(PEOPLE)
        assert rec["extra_theta"].shape == (1, km.model.n_joints, 3)
        for pid, one in fit_persons(rec):
            assert bool(one["warm_start"]) == (i > 0)
            np.testing.assert_array_equal(one["phi"], shapes[pid])
            truth = setup["truths"][pid][i]
            got = BodyParams(one["theta"], one["t"], one["phi"], one["sigma"])
            assert root_relative_errors(km.model, km, truth, got).mean() < 0.04
            # Its own place in the image (the depth trades against the size in one view).
            ray = one["t"][:2] / one["t"][2] - truth.t[:2] / truth.t[2]
            assert np.abs(ray).max() < 0.02
        assert fit_person(rec, SHORT) is None
    before = {p.name: p.read_bytes() for p in (work / "fit").iterdir()}
    res = runner.invoke(
        app, ["fit", str(work), "--model", str(setup["model"]), "--pof-source", "mediapipe"]
    )
    assert res.exit_code == 0 and "0 computed, 6 already done" in res.output
    assert {p.name: p.read_bytes() for p in (work / "fit").iterdir()} == before
