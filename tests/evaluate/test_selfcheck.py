"""The figures that need no ground truth, each on a case whose value is known."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.evaluate import selfcheck as sc
from monocap.evaluate.groundtruth import INDEX, K_STANDARD, SLICES
from monocap.io.npz import write_npz

from .conftest import make_work

B = {n.split("/")[1]: i for n, i in INDEX.items() if n.startswith("body/")}
GROUND_Y = 0.9  # camera y points down: the floor is 0.9 m below the hips


def figure(n_frames: int, depth: float = 3.0) -> np.ndarray:
    """A standing stick figure ``(F, K, 3)`` metres, camera coordinates, every point set:
    hips at y = 0, feet on the floor at y = 0.9 (toes and heels), neck 0.5 m up."""
    p = np.zeros((K_STANDARD, 3))
    for name, (x, y) in {
        "nose": (0, -0.65),
        "neck": (0, -0.5),
        "R_shoulder": (-0.2, -0.5),
        "R_elbow": (-0.25, -0.2),
        "R_wrist": (-0.27, 0.05),
        "L_shoulder": (0.2, -0.5),
        "L_elbow": (0.25, -0.2),
        "L_wrist": (0.27, 0.05),
        "R_hip": (-0.1, 0),
        "R_knee": (-0.1, 0.42),
        "R_ankle": (-0.1, 0.82),
        "L_hip": (0.1, 0),
        "L_knee": (0.1, 0.42),
        "L_ankle": (0.1, 0.82),
        "R_eye": (-0.03, -0.7),
        "L_eye": (0.03, -0.7),
        "R_ear": (-0.07, -0.68),
        "L_ear": (0.07, -0.68),
    }.items():
        p[B[name]] = (x, y, 0.0)
    for side in ("L", "R"):
        wrist = p[B[f"{side}_wrist"]]
        sl = SLICES[f"{side}_hand"]
        p[sl] = wrist + np.linspace(0, 0.15, sl.stop - sl.start)[:, None] * [0, 1, 0]
        ankle = p[B[f"{side}_ankle"]]
        p[SLICES[f"{side}_foot"]] = ankle + [[0, 0.08, -0.15], [0.03, 0.08, -0.12], [0, 0.08, 0.05]]
    sl = SLICES["face"]
    p[sl] = p[B["nose"]] + np.linspace(-0.05, 0.05, sl.stop - sl.start)[:, None] * [1, 1, 0]
    p[:, 2] += depth
    return np.repeat(p[None], n_frames, axis=0)


def test_reprojection_median_and_p90_per_group():
    proj = np.zeros((10, K_STANDARD, 2))
    det = proj.copy()
    det[:, SLICES["body"], 0] = 3.0
    det[:, SLICES["body"].start, 0] = 30.0  # one point in 18 is far off
    det[:, SLICES["face"], 1] = 4.0
    conf = np.ones((10, K_STANDARD))
    conf[:, SLICES["L_hand"]] = 0.1  # below the threshold: not counted
    det[:, SLICES["L_hand"]] = 99.0
    r = sc.reprojection(proj, det, conf, np.ones((10, K_STANDARD), bool))
    assert r["body"].median == pytest.approx(3.0) and r["body"].count == 180
    assert r["body"].p90 == pytest.approx(3.0)  # 10 of 180 at 30 px lie above the 90th
    assert r["face"].median == pytest.approx(4.0)
    assert r["hands"].median == 0.0 and r["hands"].count == 10 * 21


def test_acceleration_is_root_relative():
    f = np.arange(12, dtype=float)
    pts = figure(12)
    pts += (0.01 * f**2)[:, None, None] * [1, 0, 0]  # the whole body accelerates: no effect
    wrist = B["R_wrist"]
    pts[:, wrist, 1] += 0.002 * f**2 / 2  # 2 mm/frame² relative to the hips
    acc = sc.root_relative_acceleration(pts, np.ones(pts.shape[:2], bool))
    assert acc["body"] == pytest.approx(2.0 / 18, abs=1e-9)
    assert acc["face"] == pytest.approx(0.0, abs=1e-9)


def test_bone_length_spread():
    pts = figure(10)
    valid = np.ones(pts.shape[:2], bool)
    assert max(sc.bone_spread(pts, valid).values()) == pytest.approx(0.0, abs=1e-9)
    bone = pts[0, B["R_wrist"]] - pts[0, B["R_elbow"]]
    pts[::2, B["R_wrist"]] += 0.01 * bone / np.linalg.norm(bone)  # 1 cm longer every other frame
    s = sc.bone_spread(pts, valid)
    assert s["R_forearm"] == pytest.approx(5.0, abs=1e-6)  # std of +-5 mm
    assert s["L_forearm"] == pytest.approx(0.0, abs=1e-9)


def test_ground_plane_fitted_through_the_lowest_feet_when_they_span_an_area():
    rng = np.random.default_rng(0)
    pts = figure(40)
    pts += rng.uniform(-1, 1, (40, 1, 3)) * [1.0, 0, 1.0]  # wanders over the floor
    ground = sc.ground_plane(pts, np.ones(pts.shape[:2], bool))
    assert ground.method == "plane"
    assert ground.normal == pytest.approx([0, -1, 0], abs=1e-6)
    assert -ground.offset == pytest.approx(GROUND_Y, abs=1e-6)
    # standing on one spot: the tilt comes from the body's up
    still = sc.ground_plane(figure(5), np.ones((5, K_STANDARD), bool))
    assert still.method == "body" and -still.offset == pytest.approx(GROUND_Y)


def test_foot_skating_and_penetration():
    n = 10
    pts = figure(n)
    valid = np.ones(pts.shape[:2], bool)
    # the right foot is lifted; the left (lowest) slides 4 mm/frame along x
    pts[:, list(sc.FEET["R"]), 1] -= 0.2
    pts[:, list(sc.FEET["L"]), 0] += 0.004 * np.arange(n)[:, None]
    ground = sc.ground_plane(pts, valid)
    feet = sc.foot_figures(pts, valid, ground, fps=25.0)
    assert feet.skate_mm_per_frame == pytest.approx(4.0)
    assert feet.skate_m_per_s == pytest.approx(0.1)
    assert feet.contact_steps == n - 1
    assert feet.penetration_mm == pytest.approx(0.0)
    # one frame with the left foot 5 cm under the floor
    pts[3, list(sc.FEET["L"]), 1] += 0.05
    feet = sc.foot_figures(pts, valid, sc.ground_plane(pts, valid), fps=0.0)
    assert feet.penetration_mm == pytest.approx(5.0)
    assert feet.penetration_max_mm == pytest.approx(50.0)
    assert feet.frames_under == pytest.approx(0.1)
    assert np.isnan(feet.skate_m_per_s)
    # a standing figure does not skate
    still = figure(5)
    v = np.ones(still.shape[:2], bool)
    assert sc.foot_figures(still, v, sc.ground_plane(still, v), 30.0).skate_mm_per_frame == 0.0


def test_no_feet_gives_no_ground():
    pts = figure(4)
    valid = np.ones(pts.shape[:2], bool)
    for side in ("L", "R"):
        valid[:, list(sc.FEET[side])] = False
    assert sc.ground_plane(pts, valid) is None
    assert np.isnan(sc.foot_figures(pts, valid, None, 30.0).penetration_mm)


def test_eval_without_ground_truth_writes_every_stage(tmp_path, sequence):
    work = make_work(tmp_path / "work", sequence.gt)
    make_work(tmp_path / "work", sequence.gt, stage="refine")
    # refine fell back to fit in frame 2; fit failed frame 3
    rec = dict(np.load(work / "refine" / "000002.npz", allow_pickle=False))
    write_npz(work / "refine" / "000002.npz", {**rec, "refine_status": np.asarray("fallback")})
    (work / "fit" / "000003.npz").unlink()
    (work / "fit" / "000003.failed.json").write_text(
        json.dumps({"schema_version": 1, "frame": 3, "error": "x"})
    )
    res = CliRunner().invoke(app, ["eval", str(work)])
    assert res.exit_code == 0, res.output
    assert "| fit | 3/4 |" in res.output
    out = json.loads((work / "eval-self.json").read_text())
    assert out["kind"] == "monocap-eval-self"
    fit, refine = out["stages"]["fit"], out["stages"]["refine"]
    assert (fit["fitted"], fit["failed"]) == (3, 1)
    assert (refine["fitted"], refine["fallback"]) == (4, 1)
    # the stages predict the ground truth, detect found its projections: no 2D distance
    assert refine["reprojection_px"]["body"]["median"] == pytest.approx(0.0, abs=1e-3)
    # fit through the Butterworth baseline, scored like the stages
    filt = out["stages"]["fit+butterworth"]
    assert filt["fitted"] == 3 and filt["accel_mm"]["body"] is not None


def test_the_filtered_column_is_fit_through_the_baseline():
    from monocap.evaluate.predictions import Predictions
    from monocap.evaluate.selfcheck_work import filtered
    from monocap.refine.baseline import butterworth

    rng = np.random.default_rng(1)
    pts = figure(30) + rng.normal(0, 0.01, (30, K_STANDARD, 3))
    n = pts.shape[:2]
    pred = Predictions(
        "fit",
        pts,
        np.zeros(n + (2,)),
        np.ones(n, bool),
        np.ones(30, bool),
        np.zeros(n + (2,)),
        np.ones(n),
        np.ones(30, bool),
        np.ones(30),
    )
    out = filtered(pred, np.array([500.0, 500.0, 320.0, 180.0]), 30.0)
    assert np.allclose(out.points_3d, butterworth(pts, 30.0))
    assert out.points_2d[0, 0] == pytest.approx(
        500.0 * out.points_3d[0, 0, :2] / out.points_3d[0, 0, 2] + [320.0, 180.0]
    )
    before = sc.root_relative_acceleration(pts, pred.valid_3d)["body"]
    assert sc.root_relative_acceleration(out.points_3d, out.valid_3d)["body"] < before / 3


def test_eval_without_ground_truth_needs_results(tmp_path, sequence):
    work = make_work(tmp_path / "work", sequence.gt)
    for p in (work / "fit").iterdir():
        p.unlink()
    assert CliRunner().invoke(app, ["eval", str(work)]).exit_code == 11


def test_the_2d_distance_is_of_the_points_fit_compared(tmp_path, sequence):
    """A record's ``compared_keypoints`` (the detector's own points) are what eval measures
    against the detections; the model's keypoints, 0.05 m off here, are reported beside."""
    work = make_work(tmp_path / "work", sequence.gt)
    for f in sorted((work / "fit").glob("*.npz")):
        rec = dict(np.load(f, allow_pickle=False))
        moved = rec["keypoints"].copy()
        moved[..., 0] += 0.05
        write_npz(f, {**rec, "keypoints": moved, "compared_keypoints": rec["keypoints"]})
    res = CliRunner().invoke(app, ["eval", str(work)])
    assert res.exit_code == 0, res.output
    fit = json.loads((work / "eval-self.json").read_text())["stages"]["fit"]
    assert fit["reprojection_px"]["body"]["median"] == pytest.approx(0.0, abs=1e-3)
    assert fit["reprojection_model_px"]["body"]["median"] > 1.0
