"""The default detector's own body and foot keypoints on the default body model.

The detector (MediaPipe's pose landmarks as COCO-18 and feet) does not mark the model's
joint centres: its shoulders, neck and hips sit lower, its skeleton is about 2 % smaller
(docs/fit.md, "Detector keypoints"). ``src/monocap/data/detector_keypoints.npz``
(tools/detector_keypoints.py, learned on renders of CMU training subjects) defines each of
those points as a fixed combination of the model keypoint and nearby rest vertices: a
:class:`monocap.body.KeypointGroup` per group, skinned like the model's own keypoints. Fit's
2D terms compare the detections with these points; the keypoints fit writes and the POF
targets stay the model's, and the records carry these as ``compared_keypoints`` (what
``monocap eval`` measures against detections and labels).

File: per group G of ``GROUPS``, ``G__names`` (K,) str, ``G__vertex_kp``, ``G__vertex_index``
(int64), ``G__vertex_weight`` (float64), the same for ``joint_*``; ``model`` () str and
``n_vertices``, ``n_joints`` () int64 of the model they index; ``provenance`` () str (JSON).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from monocap.body import BodyModel, KeypointGroup
from monocap.errors import UsageError

DETECTOR_POINTS = Path(__file__).resolve().parent.parent / "data" / "detector_keypoints.npz"
GROUPS: tuple[str, ...] = ("body", "L_foot", "R_foot")
_FIELDS = ("vertex_kp", "vertex_index", "vertex_weight", "joint_kp", "joint_index", "joint_weight")


def write_detector_points(
    path: Path, model: BodyModel, groups: Mapping[str, KeypointGroup], provenance: dict
) -> None:
    """Write ``groups`` (learned for ``model``) with their provenance to ``path``."""
    arrays: dict[str, np.ndarray] = {
        "model": np.array(model.name),
        "n_vertices": np.array(model.n_vertices, np.int64),
        "n_joints": np.array(model.n_joints, np.int64),
        "provenance": np.array(json.dumps(provenance, sort_keys=True)),
    }
    for g, kp in groups.items():
        arrays[f"{g}__names"] = np.array(kp.names)
        for f in _FIELDS:
            arrays[f"{g}__{f}"] = np.asarray(getattr(kp, f))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


def load_detector_points(model: BodyModel, path: Path | None = None) -> dict[str, KeypointGroup]:
    """The detector's keypoint groups for ``model``; empty when the file was learned for
    another model (its vertex ids mean nothing there: fit then uses the model's points).
    A missing or malformed file raises UsageError."""
    path = DETECTOR_POINTS if path is None else Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if (
                str(z["model"]) != model.name
                or int(z["n_vertices"]) != model.n_vertices
                or int(z["n_joints"]) != model.n_joints
            ):
                return {}
            out = {}
            for g in GROUPS:
                names = tuple(str(n) for n in z[f"{g}__names"])
                if g not in model.keypoints or names != tuple(model.keypoints[g].names):
                    raise UsageError(f"{path}: group {g} does not match the model's keypoints")
                kp = KeypointGroup(names=names, **{f: np.asarray(z[f"{g}__{f}"]) for f in _FIELDS})
                _check(kp, model, path, g)
                out[g] = kp
            return out
    except (OSError, KeyError, ValueError) as err:
        raise UsageError(f"cannot read detector keypoints {path}: {err}") from err


def _check(kp: KeypointGroup, model: BodyModel, path: Path, group: str) -> None:
    n = len(kp.names)
    ok = (
        np.all((kp.vertex_kp >= 0) & (kp.vertex_kp < n))
        and np.all((kp.joint_kp >= 0) & (kp.joint_kp < n))
        and np.all((kp.vertex_index >= 0) & (kp.vertex_index < model.n_vertices))
        and np.all((kp.joint_index >= 0) & (kp.joint_index < model.n_joints))
    )
    total = np.bincount(kp.vertex_kp, kp.vertex_weight, n) + np.bincount(
        kp.joint_kp, kp.joint_weight, n
    )
    if not ok or not np.allclose(total, 1.0, atol=1e-6):
        raise UsageError(f"{path}: group {group} has bad indices or weights not summing to 1")
