"""Ground-truth readers: gt.npz, the joints npz and COCO-WholeBody JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from monocap import skeleton
from monocap.errors import BadGroundTruth, SourceNotFound
from monocap.evaluate.groundtruth import (
    COCO_BODY_TO_STANDARD,
    COCO_FOOT_TO_STANDARD,
    INDEX,
    K_STANDARD,
    NAMES,
    SLICES,
    load_ground_truth,
)
from monocap.io.npz import write_npz


def test_gt_npz_round_trip(gt_dir, sequence):
    gt = load_ground_truth(gt_dir)  # the folder works as well as the file
    assert gt.source == "gt.npz" and gt.points_3d.shape == (4, K_STANDARD, 3)
    np.testing.assert_allclose(gt.points_3d, sequence.gt["keypoints"], atol=1e-6)
    np.testing.assert_array_equal(gt.valid_2d, sequence.gt["in_image"])
    assert json.loads((gt_dir / "camera.json").read_text())["fx"] == sequence.gt["camera"][0]


def test_joints_npz_with_bare_names_in_millimetres(tmp_path, sequence, caplog):
    kp = sequence.gt["keypoints"]
    names = ["R_knee", "body/L_knee", "L_hand/L_index4", "pelvis_h36m"]
    cols = [INDEX["body/R_knee"], INDEX["body/L_knee"], INDEX["L_hand/L_index4"], 0]
    valid = np.ones((4, 4), bool)
    valid[1, 0] = False
    path = tmp_path / "h36m.npz"
    write_npz(
        path,
        {
            "joints": kp[:, cols] * 1000.0,
            "names": np.asarray(names),
            "unit": np.asarray("mm"),
            "frames": np.arange(10, 14),
            "valid": valid,
        },
    )
    gt = load_ground_truth(path)
    assert gt.source == "joints-npz" and gt.frames.tolist() == [10, 11, 12, 13]
    np.testing.assert_allclose(gt.points_3d[:, INDEX["body/L_knee"]], kp[:, cols[1]], atol=1e-6)
    assert gt.valid_3d.sum() == 4 * 3 - 1  # the unknown name is ignored, one point invalid
    assert not gt.valid_3d[1, INDEX["body/R_knee"]] and not gt.has_2d
    assert "pelvis_h36m" in caplog.text


@pytest.mark.parametrize(
    "arrays",
    [
        {"joints": np.zeros((2, 1, 3)), "names": np.asarray(["hip_center"])},  # no known name
        {"joints": np.zeros((2, 3)), "names": np.asarray(["nose"])},  # wrong shape
        {"names": np.asarray(["nose"])},  # no joints
        {"joints": np.zeros((2, 1, 3)), "names": np.asarray(["nose"]), "unit": np.asarray("in")},
        {"joints": np.zeros((2, 1, 3)), "names": np.asarray(["nose"]), "keypoint_defs": "mine"},
    ],
)
def test_bad_joints_npz(tmp_path, arrays):
    path = tmp_path / "bad.npz"
    write_npz(path, arrays)
    with pytest.raises(BadGroundTruth):
        load_ground_truth(path)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(SourceNotFound):
        load_ground_truth(tmp_path / "nothing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(BadGroundTruth):
        load_ground_truth(tmp_path / "junk.npz")
    (tmp_path / "junk.json").write_text("{")
    with pytest.raises(BadGroundTruth):
        load_ground_truth(tmp_path / "junk.json")


def _coco_annotation(xy: np.ndarray, image_id: int) -> dict:
    """A COCO-WholeBody person from standard-layout points (all labelled)."""

    def triplets(points):
        return np.concatenate([points, np.full((len(points), 1), 2.0)], axis=1).ravel().tolist()

    body = xy[[INDEX[f"body/{n}"] for n in COCO_BODY_TO_STANDARD]]
    foot = xy[[INDEX[n] for n in COCO_FOOT_TO_STANDARD]]
    face = np.zeros((68, 2))
    for name, ids in skeleton.FACE_FROM_IBUG68.items():
        face[list(ids)] = xy[INDEX[f"face/{name}"]]
    return {
        "image_id": image_id,
        "keypoints": triplets(body),
        "foot_kpts": triplets(foot),
        "face_kpts": triplets(face),
        "lefthand_kpts": triplets(xy[SLICES["L_hand"]]),
        "righthand_kpts": triplets(xy[SLICES["R_hand"]]),
    }


def test_coco_wholebody_in_natural_image_order(tmp_path, sequence):
    xy = sequence.gt["keypoints_2d"].astype(np.float64)
    # Image ids in scrambled order, names whose natural order differs from lexical.
    images = [{"id": 100 + f, "file_name": f"f{f + 9}.png"} for f in (2, 0, 3, 1)]
    anns = [_coco_annotation(xy[f], 100 + f) for f in range(4)]
    anns.append({"image_id": 100, "keypoints": [0.0] * 51})  # a second, unlabelled person
    path = tmp_path / "wb.json"
    path.write_text(json.dumps({"images": images, "annotations": anns}))
    gt = load_ground_truth(path)
    assert gt.source == "coco-wholebody" and not gt.has_3d
    # Neck is the shoulders' midpoint, so it differs from the model's own neck point.
    neck = INDEX["body/neck"]
    others = [k for k in range(K_STANDARD) if k != neck]
    np.testing.assert_allclose(gt.points_2d[:, others], xy[:, others], atol=1e-4)
    shoulders = xy[:, [INDEX["body/R_shoulder"], INDEX["body/L_shoulder"]]].mean(axis=1)
    np.testing.assert_allclose(gt.points_2d[:, neck], shoulders, atol=1e-4)
    assert gt.valid_2d.all()


def test_standard_layout_matches_the_skeleton():
    assert NAMES[:18] == tuple(f"body/{n}" for n in skeleton.BODY_KEYPOINTS)
    assert NAMES[SLICES["R_hand"]][0] == "R_hand/R_wrist"
    assert NAMES[-1] == f"face/{skeleton.FACE_KEYPOINTS[-1]}"


def test_coco_flag_one_is_labelled_but_hidden(tmp_path, sequence):
    xy = sequence.gt["keypoints_2d"][0].astype(np.float64)
    ann = _coco_annotation(xy, 1)
    ann["keypoints"][3 * 0 + 2] = 1.0  # the nose: labelled, not visible
    path = tmp_path / "wb.json"
    path.write_text(json.dumps({"images": [{"id": 1, "file_name": "a.png"}], "annotations": [ann]}))
    gt = load_ground_truth(path)
    nose = INDEX["body/nose"]
    assert gt.valid_2d[0, nose] and not gt.visible[0, nose]
    assert gt.visible[0, INDEX["body/neck"]]


def test_box_overlap_picks_the_annotation():
    from monocap.evaluate.matching import iou, points_box

    a = np.array([0.0, 0.0, 10.0, 10.0])
    assert iou(a, a) == 1.0
    assert iou(a, np.array([5.0, 0.0, 15.0, 10.0])) == pytest.approx(50 / 150)
    assert iou(a, np.array([20.0, 20.0, 30.0, 30.0])) == 0.0
    assert iou(a, np.full(4, np.nan)) == 0.0
    pts = np.array([[1.0, 2.0], [5.0, -1.0], [np.nan, 0.0]])
    assert points_box(pts, np.array([True, True, True])).tolist() == [1.0, -1.0, 5.0, 2.0]
    assert np.isnan(points_box(pts, np.zeros(3, bool))).all()


def test_a_truth_of_detector_points_is_scored_against_the_compared_points(tmp_path, sequence):
    """``keypoint_defs = "detector"``: the records' ``compared_keypoints`` are scored, not
    their model keypoints (here the arms' 4 cm off)."""
    from typer.testing import CliRunner

    from monocap.cli.app import app

    from .conftest import make_work

    work = make_work(tmp_path / "work", sequence.gt)
    for f in sorted((work / "fit").glob("*.npz")):
        rec = dict(np.load(f, allow_pickle=False))
        moved = rec["keypoints"].copy()
        moved[..., 2:8, 0] += 0.04  # shoulders, elbows, wrists
        write_npz(f, {**rec, "keypoints": moved, "compared_keypoints": rec["keypoints"]})
    body = [INDEX[f"body/{n}"] for n in skeleton.BODY_KEYPOINTS]
    truth = sequence.gt["keypoints"][:, body]
    scores = {}
    for defs in ("model", "detector"):
        path = tmp_path / f"{defs}.npz"
        names = np.asarray(skeleton.BODY_KEYPOINTS)
        write_npz(path, {"joints": truth, "names": names, "keypoint_defs": np.asarray(defs)})
        out = tmp_path / f"{defs}.json"
        res = CliRunner().invoke(app, ["eval", str(work), "--gt", str(path), "--out", str(out)])
        assert res.exit_code == 0, res.output
        scores[defs] = json.loads(out.read_text())["groups"]["body"]["pa_mpjpe_mm"]
    assert scores["detector"] == pytest.approx(0.0, abs=1e-3)
    assert scores["model"] > 1.0
