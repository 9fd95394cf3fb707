"""Ground truth for ``monocap eval --gt``: gt.npz, joints npz and COCO-WholeBody JSON, broken."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from monocap.io.npz import read_npz

from .conftest import GT_HELPERS
from .fuzzlib import (
    array_mutants,
    assert_clean_failure,
    assert_no_traceback,
    broken_bytes,
    invoke,
    json_mutants,
    snapshot,
)


def _npz(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _eval(work: Path, gt: Path):
    res = invoke("eval", work, "--gt", gt, "-q")
    assert_no_traceback(res)
    return res


def _scores_are_real(work: Path) -> None:
    scores = json.loads((work / "eval.json").read_text())
    assert any(v is not None for g in scores["groups"].values() for v in g.values())


def test_gt_npz_broken(eval_work):
    work, gt_dir = eval_work
    path = gt_dir / "gt.npz"
    good = read_npz(path)
    before = snapshot(work)
    cases = list(broken_bytes(path.read_bytes()))
    for field in ("frames", "keypoints", "keypoints_2d", "in_image", "camera", "keypoint_starts"):
        for what, value in array_mutants(good[field]):
            cases.append((f"{field}: {what}", _npz({**good, field: value})))
    cases.append(("frames missing", _npz({k: v for k, v in good.items() if k != "frames"})))
    refused = 0
    for what, data in cases:
        path.write_bytes(data)
        res = _eval(work, path)
        if res.exit_code == 0:
            _scores_are_real(work)  # accepted only when it still is ground truth of something
            (work / "eval.json").unlink()
        else:
            assert_clean_failure(res, 15), what
            refused += 1
    assert refused >= len(cases) - 8, [w for w, _ in cases]
    assert snapshot(work) == before


def test_ground_truth_of_other_frames(eval_work):
    work, gt_dir = eval_work
    good = read_npz(gt_dir / "gt.npz")
    (gt_dir / "gt.npz").write_bytes(_npz({**good, "frames": good["frames"] + 1000}))
    assert_clean_failure(_eval(work, gt_dir), 15, "none of its")
    assert not (work / "eval.json").exists()


def test_joints_npz_broken(eval_work, tmp_path: Path):
    work, _ = eval_work
    good = {
        "joints": np.random.default_rng(0).normal(size=(4, 3, 3)) + [0, 0, 3],
        "names": np.asarray(["R_knee", "L_knee", "neck"]),
    }
    path = tmp_path / "joints.npz"
    path.write_bytes(_npz(good))
    assert _eval(work, path).exit_code == 0
    cases = []
    for field in ("joints", "names"):
        for what, value in array_mutants(good[field]):
            cases.append((f"{field}: {what}", {**good, field: value}))
    cases += [
        ("frames short", {**good, "frames": np.arange(3)}),
        ("frames repeat", {**good, "frames": np.zeros(4, np.int64)}),
        ("frames negative", {**good, "frames": -np.arange(1, 5)}),
        ("valid short", {**good, "valid": np.ones((2, 3), bool)}),
        ("unit", {**good, "unit": np.asarray("furlong")}),
        ("names unknown", {**good, "names": np.asarray(["a", "b", "c"])}),
    ]
    for what, arrays in cases:
        path.write_bytes(_npz(arrays))
        res = _eval(work, path)
        if res.exit_code == 0:
            _scores_are_real(work)
        else:
            assert_clean_failure(res, 15), what


def test_coco_json_broken(eval_work, tmp_path: Path, synth_sequence):
    work, _ = eval_work
    xy = synth_sequence.gt["keypoints_2d"].astype(np.float64)
    good = {
        "images": [{"id": f, "file_name": f"{f:06d}.png"} for f in range(4)],
        "annotations": [GT_HELPERS._coco_annotation(xy[f], f) for f in range(4)],
    }
    path = tmp_path / "wb.json"
    path.write_text(json.dumps(good))
    assert _eval(work, path).exit_code == 0
    one = {"images": good["images"][:1], "annotations": good["annotations"][:1]}
    cases = [(w, json.dumps(b).encode()) for w, b in json_mutants(one, per_leaf=2)]
    cases += list(broken_bytes(json.dumps(good).encode()))
    cases += [("deep", b"[" * 50000), ("a list", b"[1, 2]"), ("null", b"null")]
    refused = 0
    for what, data in cases:
        path.write_bytes(data)
        res = _eval(work, path)
        if res.exit_code == 0:
            _scores_are_real(work)
        else:
            assert_clean_failure(res, 15), what
            refused += 1
    assert refused > len(cases) // 3


def test_out_of_date_results_are_not_scored(eval_work):
    from monocap.io.npz import json_field, write_npz
    from monocap.io.workdir import WorkDir

    work, gt_dir = eval_work
    wd = WorkDir(work)
    for i in wd.frame_indices("fit"):  # each made from a detect result that is gone now
        rec = wd.read_frame("fit", i)
        rec.update(
            schema_version=np.int64(1),
            fingerprint=np.asarray("f" * 32),
            upstream=json_field({f"detect/{i:06d}": "0" * 32}),
        )
        write_npz(wd.frame_path("fit", i), rec)
    for p in (work / "detect").glob("*.npz"):
        p.unlink()
    assert_clean_failure(_eval(work, gt_dir), 15, "none of its")
