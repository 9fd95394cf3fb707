"""Fixtures for the evaluation tests: one small synthetic sequence and work directories."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from monocap.body import load_body_model
from monocap.evaluate.groundtruth import SLICES, write_gt
from monocap.evaluate.synth import SynthSettings, synthesize
from monocap.io.npz import write_npz

SMALL = SynthSettings(frames=4, width=160, height=120, seed=5, motion="gesture")


@pytest.fixture(scope="session")
def model():
    return load_body_model()


@pytest.fixture(scope="session")
def sequence(model):
    return synthesize(model, SMALL)


@pytest.fixture
def gt_dir(tmp_path: Path, sequence) -> Path:
    out = tmp_path / "synth"
    out.mkdir()
    write_gt(out, sequence.gt)
    return out


def make_work(
    root: Path,
    gt: dict,
    keypoints: np.ndarray | None = None,
    detect_xy: np.ndarray | None = None,
    detect_conf: np.ndarray | None = None,
    stage: str = "fit",
) -> Path:
    """A work directory whose ``stage`` predicts ``keypoints`` (F, K, 3) (default: the
    ground truth itself) and whose detect found ``detect_xy`` (F, K, 2) (default: the
    ground truth's 2D points) with ``detect_conf`` (F, K) (default 1)."""
    kp = gt["keypoints"] if keypoints is None else keypoints
    xy = gt["keypoints_2d"] if detect_xy is None else detect_xy
    n_f, n_k = kp.shape[:2]
    conf = np.ones((n_f, n_k)) if detect_conf is None else detect_conf
    w, h = (int(v) for v in gt["image_size"])
    fx, fy, cx, cy = (float(v) for v in gt["camera"])
    root.mkdir(parents=True, exist_ok=True)
    meta = {
        "schema_version": 1,
        "source": {
            "kind": "images",
            "path": "frames",
            "fingerprint": "0" * 16,
            "frame_count": n_f,
            "fps": 30.0,
            "image_size": [w, h],
        },
        "camera": {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "origin": "test"},
        "frames": {"start": 0, "end": None, "step": 1},
    }
    (root / "meta.json").write_text(json.dumps(meta))
    (root / stage).mkdir(exist_ok=True)
    (root / "detect").mkdir(exist_ok=True)
    for f in range(n_f):
        write_npz(
            root / stage / f"{f:06d}.npz",
            {
                "keypoints": kp[f].astype(np.float32),
                "keypoint_groups": gt["keypoint_groups"],
                "keypoint_starts": gt["keypoint_starts"],
                "camera": gt["camera"],
            },
        )
        det = {"presence": np.float32(1.0)}
        for g in ("body", "L_hand", "R_hand", "face"):  # fields prefixed with the group's name
            det[f"{g}_xy"] = xy[f, SLICES[g]].astype(np.float32)
            det[f"{g}_conf"] = conf[f, SLICES[g]].astype(np.float32)
        det["feet_xy"] = np.stack([xy[f, SLICES["L_foot"]], xy[f, SLICES["R_foot"]]])
        det["feet_conf"] = np.stack([conf[f, SLICES["L_foot"]], conf[f, SLICES["R_foot"]]])
        write_npz(root / "detect" / f"{f:06d}.npz", det)
    return root
