"""Per-frame series a person plots or tabulates, read from a work directory.

Joint trajectories (F, 3) per stage, in camera coordinates, and per-frame quality
(reprojection error per keypoint group, detection confidence), with NaN for frames a stage
lacks. Keypoints are named in the standard layout of :mod:`monocap.evaluate.groundtruth`:
``body/L_shoulder``, ``L_hand/L_index4``, ``face/nose_tip``; a bare body name such as
``L_shoulder`` also works.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monocap.errors import NoFrames, UsageError
from monocap.evaluate.groundtruth import INDEX, NAMES, load_ground_truth, standard_from_groups
from monocap.export.sequence import PARAM_STAGES, load_sequence
from monocap.io.workdir import Freshness, WorkDir
from monocap.skeleton import KEYPOINT_GROUPS

# Detect record field prefix -> keypoint group, for the groups with their own fields.
CONF_GROUPS = {g.record_prefix: g.value for g in KEYPOINT_GROUPS if not g.is_foot}


def keypoint_index(name: str) -> int:
    """Index of a keypoint in the standard layout; raises UsageError naming the choices."""
    qualified = name if "/" in name else f"body/{name}"
    if qualified not in INDEX:
        examples = ", ".join(n.split("/")[1] for n in NAMES[:18])
        raise UsageError(
            f"unknown keypoint {name!r}: use a body name ({examples}) or "
            "group/name such as L_hand/L_index4 or face/nose_tip"
        )
    return INDEX[qualified]


@dataclass(frozen=True)
class Trajectories:
    """``frames[label]`` (F,) source indices and ``points[label]`` (F, 3) metres per source."""

    frames: dict[str, np.ndarray]
    points: dict[str, np.ndarray]


def trajectories(work: WorkDir, keypoint: str, gt: Path | None = None) -> Trajectories:
    """The keypoint's 3D path in every parameter stage present (and the ground truth)."""
    k = keypoint_index(keypoint)
    frames, points = {}, {}
    for stage in reversed(PARAM_STAGES):  # fit first, then refine
        if not work.frame_indices(stage):
            continue
        seq = load_sequence(work, stage, required=("keypoints",))
        std, _ = standard_from_groups(
            seq.arrays["keypoints"], seq.names("keypoint_groups"), seq.arrays["keypoint_starts"][0]
        )
        frames[stage], points[stage] = seq.frames, std[:, k]
    if gt is not None:
        truth = load_ground_truth(gt)
        if not truth.has_3d:
            raise UsageError(f"{gt} has no 3D ground truth to plot")
        frames["ground truth"], points["ground truth"] = truth.frames, truth.points_3d[:, k]
    if not points:
        raise NoFrames(f"{work.root} has no fit or refine results to plot")
    return Trajectories(frames, points)


@dataclass(frozen=True)
class Quality:
    """Per selected frame ``frames (F,)``: ``reprojection_px[group]`` and ``confidence[group]``
    (mean detection confidence), NaN where a frame has no result."""

    frames: np.ndarray
    reprojection_px: dict[str, np.ndarray]
    confidence: dict[str, np.ndarray]


def quality(work: WorkDir, stage: str) -> Quality:
    """Reprojection error of ``stage`` and detection confidence, per frame and group."""
    frames = np.asarray(work.read_meta().selected())
    reproj: dict[str, np.ndarray] = {}
    conf = {g: np.full(len(frames), np.nan) for g in CONF_GROUPS.values()}
    fresh = Freshness(work)
    for i, f in enumerate(frames):
        rec = work.read_current(stage, int(f), ("reproj_groups", "reproj_px"), fresh)
        if rec and "reproj_px" in rec:
            for g, e in zip(rec["reproj_groups"], rec["reproj_px"], strict=True):
                reproj.setdefault(str(g), np.full(len(frames), np.nan))[i] = float(e)
        det = work.read_current("detect", int(f), tuple(f"{p}_conf" for p in CONF_GROUPS), fresh)
        for prefix, g in CONF_GROUPS.items():
            if det and f"{prefix}_conf" in det and det[f"{prefix}_conf"].size:
                conf[g][i] = float(np.nanmean(det[f"{prefix}_conf"]))
    return Quality(frames, reproj, conf)


def stage_people(work: WorkDir, stage: str) -> list[int | None]:
    """The track ids in ``stage``'s records (ascending), or ``[None]`` for one person."""
    ids: set[int] = set()
    fresh = Freshness(work)
    for index in work.frame_indices(stage):
        rec = work.read_current(stage, index, ("person_ids",), fresh)
        if rec is None or "person_ids" not in rec:
            continue
        ids.update(int(i) for i in np.asarray(rec["person_ids"]).reshape(-1))
    return sorted(ids) or [None]
