"""``monocap synth`` and ``monocap eval`` through the CLI: files, tables and exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.cli.app import app

from .conftest import make_work

runner = CliRunner()


def test_synth_writes_frames_gt_and_camera(tmp_path):
    out = tmp_path / "clip"
    args = ["synth", str(out), "--frames", "2", "--size", "96x80", "--seed", "1", "--view", "back"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["000000.png", "000001.png"]
    with np.load(out / "gt.npz", allow_pickle=False) as gt:
        assert gt["keypoints"].shape[:2] == (2, 96) and str(gt["view"]) == "back"
    assert set(json.loads((out / "camera.json").read_text())) == {"fx", "fy", "cx", "cy"}
    first = (out / "frames" / "000000.png").read_bytes()
    again = runner.invoke(app, args)
    assert again.exit_code == 2  # refuses to overwrite
    assert runner.invoke(app, [*args, "--force"]).exit_code == 0
    assert (out / "frames" / "000000.png").read_bytes() == first  # deterministic


@pytest.mark.parametrize("fmt, name", [("mp4", "video.mp4"), ("jpg", "frames/000002.jpg")])
def test_synth_mp4_and_jpg(tmp_path, fmt, name):
    res = runner.invoke(
        app,
        [
            "synth",
            str(tmp_path / "v"),
            "--frames",
            "3",
            "--size",
            "96x64",
            "--format",
            fmt,
            "--noise",
            "0",
        ],
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "v" / name).stat().st_size > 0


def test_synth_user_errors(tmp_path):
    assert runner.invoke(app, ["synth", str(tmp_path / "a"), "--size", "big"]).exit_code == 2
    assert runner.invoke(app, ["synth", str(tmp_path / "a"), "--motion", "tango"]).exit_code == 2
    assert runner.invoke(app, ["synth", str(tmp_path / "a"), "--noise", "-1"]).exit_code == 2
    bvh = tmp_path / "bad.bvh"
    bvh.write_text("HIERARCHY ROOT")
    assert runner.invoke(app, ["synth", str(tmp_path / "a"), "--motion", str(bvh)]).exit_code == 15


def test_eval_prints_a_table_and_writes_json(tmp_path, gt_dir, sequence):
    work = make_work(tmp_path / "work", sequence.gt)
    res = runner.invoke(app, ["eval", str(work), "--gt", str(gt_dir)])
    assert res.exit_code == 0, res.output
    assert "| body | 0.0 | 0.0 |" in res.output
    scores = json.loads((work / "eval.json").read_text())
    assert scores["stage"] == "fit" and scores["frames"] == 4
    assert scores["groups"]["hands"]["mpjpe_mm"] < 1e-3


def test_eval_refine_stage(tmp_path, gt_dir, sequence):
    kp = sequence.gt["keypoints"] + np.array([0.0, 0.0, 0.01])
    work = make_work(tmp_path / "work", sequence.gt, keypoints=kp, stage="refine")
    res = runner.invoke(
        app, ["eval", str(work), "--gt", str(gt_dir / "gt.npz"), "--stage", "refine", "-q"]
    )
    assert res.exit_code == 0, res.output
    assert json.loads((work / "eval-refine.json").read_text())["stage_frames"] == 4


def test_eval_user_errors(tmp_path, gt_dir, sequence):
    work = make_work(tmp_path / "work", sequence.gt)
    assert runner.invoke(app, ["eval", str(work), "--gt", str(tmp_path / "no")]).exit_code == 3
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"junk")
    assert runner.invoke(app, ["eval", str(work), "--gt", str(bad)]).exit_code == 15
    empty = tmp_path / "empty"
    empty.mkdir()
    assert runner.invoke(app, ["eval", str(empty), "--gt", str(gt_dir)]).exit_code == 11


def test_synth_from_bvh_with_a_joint_map(tmp_path, model):
    from .test_bvh import bvh_text

    rows = [[0.0] * 15, [0.0] * 6 + [0.0, -20.0, 0.0] + [0.0, 40.0, 0.0] + [0.0] * 3]
    bvh = tmp_path / "leg.bvh"
    bvh.write_text(bvh_text(model, rows))
    names = {
        "Hips": "root",
        "LeftUpLeg": "upperleg01.L",
        "LeftLeg": "lowerleg01.L",
        "LeftFoot": "foot.L",
    }
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps(names))
    out = tmp_path / "bvhclip"
    res = runner.invoke(
        app,
        [
            "synth",
            str(out),
            "--frames",
            "2",
            "--size",
            "96x80",
            "--motion",
            str(bvh),
            "--joint-map",
            str(mapping),
        ],
    )
    assert res.exit_code == 0, res.output
    with np.load(out / "gt.npz", allow_pickle=False) as gt:
        assert str(gt["motion"]) == "bvh"
        knee = model.joint("lowerleg01.L")
        assert np.linalg.norm(gt["theta"][0, knee]) < 1e-6
        assert np.degrees(np.linalg.norm(gt["theta"][1, knee])) == pytest.approx(40.0, abs=0.1)
    bad_map = tmp_path / "bad.json"
    bad_map.write_text(json.dumps({"Hips": "no_such_joint"}))
    res = runner.invoke(
        app,
        [
            "synth",
            str(tmp_path / "b"),
            "--frames",
            "2",
            "--motion",
            str(bvh),
            "--joint-map",
            str(bad_map),
        ],
    )
    assert res.exit_code == 2


def test_synth_backgrounds_from_a_folder(tmp_path):
    import cv2

    bgs = tmp_path / "bgs"
    bgs.mkdir()
    cv2.imwrite(str(bgs / "a.png"), np.full((50, 70, 3), (0, 0, 255), np.uint8))  # red
    out = tmp_path / "clip"
    res = runner.invoke(
        app,
        [
            "synth",
            str(out),
            "--frames",
            "1",
            "--size",
            "96x80",
            "--backgrounds",
            str(bgs),
            "--noise",
            "0",
        ],
    )
    assert res.exit_code == 0, res.output
    img = cv2.imread(str(out / "frames" / "000000.png"))
    assert tuple(int(v) for v in img[2, 2]) == (0, 0, 255)  # a corner shows the picture
    empty = tmp_path / "none"
    empty.mkdir()
    res = runner.invoke(app, ["synth", str(tmp_path / "c"), "--backgrounds", str(empty)])
    assert res.exit_code == 4


def test_eval_against_coco_wholebody_2d(tmp_path, sequence):
    from .test_groundtruth import _coco_annotation

    xy = sequence.gt["keypoints_2d"].astype(np.float64)
    images = [{"id": f, "file_name": f"{f:06d}.png"} for f in range(4)]
    anns = [_coco_annotation(xy[f], f) for f in range(4)]
    gt = tmp_path / "wb.json"
    gt.write_text(json.dumps({"images": images, "annotations": anns}))
    work = make_work(tmp_path / "work", sequence.gt)
    res = runner.invoke(app, ["eval", str(work), "--gt", str(gt), "-q"])
    assert res.exit_code == 0, res.output
    scores = json.loads((work / "eval.json").read_text())
    assert scores["gt_source"] == "coco-wholebody"
    hands = scores["groups"]["hands"]
    assert hands["mpjpe_mm"] is None and hands["detect_error_px"] < 1e-3
    assert scores["groups"]["body"]["detected"] == 1.0


def test_coco_scores_the_captured_person_not_the_most_labelled(tmp_path, sequence):
    from .test_groundtruth import _coco_annotation

    xy = sequence.gt["keypoints_2d"].astype(np.float64)
    images = [{"id": f, "file_name": f"{f:06d}.png"} for f in range(4)]
    anns = []
    for f in range(4):
        captured = _coco_annotation(xy[f], f)
        captured["id"] = 10 + f
        captured["lefthand_kpts"] = [0.0] * 63  # fewer labelled points than the other
        other = _coco_annotation(xy[f] + [400.0, 0.0], f)  # someone else, further right
        other["id"] = 20 + f
        anns += [other, captured]
    gt = tmp_path / "two.json"
    gt.write_text(json.dumps({"images": images, "annotations": anns}))
    work = make_work(tmp_path / "work", sequence.gt)
    res = runner.invoke(app, ["eval", str(work), "--gt", str(gt)])
    assert res.exit_code == 0, res.output
    assert "frame 0: annotation 10 of 2 people" in res.output
    scores = json.loads((work / "eval.json").read_text())
    assert [m["annotation_id"] for m in scores["person_match"]] == [10, 11, 12, 13]
    assert scores["person_match"][0]["iou"] > 0.9
    assert scores["groups"]["body"]["error_2d_px"] < 0.01  # the other is 400 px away
