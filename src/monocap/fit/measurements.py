"""What the fitter consumes from one frame of ``monocap detect``, as one dataclass.

Keypoint groups (skeleton.py order; the body model's group names): ``body`` 18
(BODY_KEYPOINTS), ``L_hand`` and ``R_hand`` 21 each (HAND_KEYPOINTS), ``L_foot`` and
``R_foot`` 3 each (FOOT_KEYPOINTS), ``face`` (FACE_KEYPOINTS). Part groups with POFs:
``body`` 17 (BODY_PARTS), ``L_hand`` and ``R_hand`` 20 each (HAND_PARTS). A missing group, or a
keypoint with confidence 0 or NaN coordinates, simply contributes no residuals.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from monocap import skeleton
from monocap.errors import FrameError
from monocap.pof import Orientations
from monocap.skeleton import KEYPOINT_GROUPS, POF_GROUPS, Group

__all__ = ["KEYPOINT_GROUPS", "PART_GROUPS", "Keypoints2D", "Measurements", "Orientations"]

# (P, 2) parts of each group with POFs.
PART_GROUPS: dict[Group, np.ndarray] = {g: skeleton.parts_array(g.parts) for g in POF_GROUPS}
# Minimum confidence for a body keypoint to count towards the person's box.
BOX_MIN_CONF = 0.2


@dataclass(frozen=True)
class Keypoints2D:
    """``uv`` (K, 2) float64, pixels of the source image; ``conf`` (K,) float64 in [0, 1]."""

    uv: np.ndarray
    conf: np.ndarray


@dataclass(frozen=True)
class Measurements:
    """One frame's detections: keypoint groups and POF groups by name (module docstring)."""

    keypoints: Mapping[str, Keypoints2D] = field(default_factory=dict)
    pofs: Mapping[str, Orientations] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, kp in self.keypoints.items():
            want = len(Group.parse(name).keypoint_names)
            if kp.uv.shape != (want, 2) or kp.conf.shape != (want,):
                raise ValueError(
                    f"keypoint group {name}: expected ({want}, 2) and ({want},), "
                    f"got {kp.uv.shape} and {kp.conf.shape}"
                )
        for name, po in self.pofs.items():
            if name not in PART_GROUPS:
                raise ValueError(f"unknown part group {name!r}")
            want = len(PART_GROUPS[name])
            if po.dirs.shape != (want, 3) or po.conf.shape != (want,):
                raise ValueError(
                    f"part group {name}: expected ({want}, 3) and ({want},), "
                    f"got {po.dirs.shape} and {po.conf.shape}"
                )

    def confident(self, group: str, min_conf: float = BOX_MIN_CONF) -> np.ndarray:
        """Boolean (K,) mask of the group's usable keypoints (all False when absent)."""
        kp = self.keypoints.get(group)
        if kp is None:
            return np.zeros(len(Group.parse(group).keypoint_names), dtype=bool)
        ok = np.nan_to_num(kp.conf) >= min_conf
        return ok & np.all(np.isfinite(kp.uv), axis=1)

    def total_confidence(self) -> float:
        """Sum of the body keypoint confidences: how well a frame is seen (shape frames)."""
        kp = self.keypoints.get("body")
        return 0.0 if kp is None else float(np.nansum(np.clip(kp.conf, 0.0, 1.0)))


def inside_image(uv: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """(K,) bool: points ``uv`` (K, 2) pixels inside the image of size (W, H); NaN: False."""
    uv = np.nan_to_num(np.asarray(uv, dtype=np.float64), nan=-1.0)
    w, h = image_size
    return (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)


def drop_outside_image(meas: Measurements, image_size: tuple[int, int]) -> Measurements:
    """``meas`` with the confidence of every keypoint outside the image set to 0.

    The default detector extrapolates what the frame cuts off (legs below the border at
    confidence ~0.6, 0.4 box off on the validation renders, docs/fit.md); such a guess is
    no measurement of where the body projects. POFs are kept (the lifter masks its own
    inputs the same way)."""
    kps = {
        g: Keypoints2D(kp.uv, np.where(inside_image(kp.uv, image_size), kp.conf, 0.0))
        for g, kp in meas.keypoints.items()
    }
    return Measurements(kps, meas.pofs)


def box_size(meas: Measurements, fallback: float) -> float:
    """Larger side in pixels of the box around the confident keypoints (body first).

    Falls back to the other groups, then to ``fallback`` (e.g. the image height), so the
    2D normalisation of :mod:`monocap.fit.terms` is always defined.
    """
    for groups in (("body",), tuple(KEYPOINT_GROUPS)):
        pts = [meas.keypoints[g].uv[meas.confident(g)] for g in groups if g in meas.keypoints]
        pts = [p for p in pts if len(p)]
        if pts:
            allp = np.concatenate(pts)
            if len(allp) >= 2:
                side = float(np.max(allp.max(axis=0) - allp.min(axis=0)))
                if side > 1.0:
                    return side
    return float(fallback)


# Fields of WORK/detect/NNNNNN.npz the fitter reads (docs/format.md): prefix -> group.
_DETECT_KEYPOINTS = {g.record_prefix: g for g in KEYPOINT_GROUPS if not g.is_foot}
_DETECT_PARTS = {g.record_prefix: g for g in POF_GROUPS}
DETECT_FIELDS: tuple[str, ...] = tuple(
    [f"{p}_{s}" for p in _DETECT_KEYPOINTS for s in ("xy", "conf")]
    + [f"{p}_{s}" for p in _DETECT_PARTS for s in ("dir", "dir_conf")]
    + ["feet_xy", "feet_conf"]
)


def _f64(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64)


def from_detect(rec: Mapping[str, np.ndarray]) -> Measurements:
    """Measurements from a detect record (the fields of ``DETECT_FIELDS``; absent ones skip).

    ``feet_xy`` (2, 3, 2) and ``feet_conf`` (2, 3) are left then right foot. Confidences are
    clipped to [0, 1] (NaN: 0); a record whose fields are not arrays of the documented
    shapes raises FrameError (a damaged or foreign file: that frame fails, not the run).
    """
    try:
        return _from_detect(rec)
    except (ValueError, TypeError, IndexError) as err:
        raise FrameError(f"unusable detect record: {err}") from err


def _conf(a) -> np.ndarray:
    return np.clip(np.nan_to_num(_f64(a), nan=0.0, posinf=0.0, neginf=0.0), 0.0, 1.0)


def _from_detect(rec: Mapping[str, np.ndarray]) -> Measurements:
    kps: dict[str, Keypoints2D] = {}
    pofs: dict[str, Orientations] = {}
    for prefix, group in _DETECT_KEYPOINTS.items():
        if f"{prefix}_xy" in rec and f"{prefix}_conf" in rec:
            kps[group] = Keypoints2D(_f64(rec[f"{prefix}_xy"]), _conf(rec[f"{prefix}_conf"]))
    for prefix, group in _DETECT_PARTS.items():
        if f"{prefix}_dir" in rec and f"{prefix}_dir_conf" in rec:
            dirs, conf = _f64(rec[f"{prefix}_dir"]), _conf(rec[f"{prefix}_dir_conf"])
            if dirs.ndim == 2 and conf.shape == dirs.shape[:1]:
                # A broken vector is no measurement: not finite, or far from unit length.
                with np.errstate(over="ignore", invalid="ignore"):
                    norm = np.linalg.norm(dirs, axis=1)
                bad = ~np.all(np.isfinite(dirs), axis=1) | ~((norm > 0.5) & (norm < 2.0))
                bad &= conf > 0
                dirs, conf = np.where(bad[:, None], 0.0, dirs), np.where(bad, 0.0, conf)
            pofs[group] = Orientations(dirs, conf)
    if "feet_xy" in rec and "feet_conf" in rec:
        xy, conf = _f64(rec["feet_xy"]), _conf(rec["feet_conf"])
        if xy.shape != (2, 3, 2) or conf.shape != (2, 3):
            raise ValueError(f"feet: expected (2, 3, 2) and (2, 3), got {xy.shape}, {conf.shape}")
        kps[Group.L_foot] = Keypoints2D(xy[0], conf[0])
        kps[Group.R_foot] = Keypoints2D(xy[1], conf[1])
    try:
        return Measurements(kps, pofs)
    except ValueError as err:  # a record of other shapes (another detector, a damaged file)
        raise FrameError(f"unusable detect record: {err}") from err


def has_person(meas: Measurements) -> bool:
    """Whether any group has at least two confident keypoints."""
    return any(np.count_nonzero(meas.confident(g)) >= 2 for g in meas.keypoints)
