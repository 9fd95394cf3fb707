"""Figures that need no ground truth: how consistent a capture is with its detections and
with physics (pure functions; docs/eval.md, "Without ground truth").

Inputs are sequences in the standard layout of :mod:`monocap.evaluate.groundtruth`:
``points (F, K, 3)`` metres, camera coordinates (OpenCV: y down), ``valid (F, K) bool``;
rows are the work directory's selected frames in order. The camera is assumed static
(foot skating and the ground are measured in camera coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monocap import skeleton
from monocap.evaluate import metrics
from monocap.evaluate.groundtruth import INDEX, SLICES
from monocap.evaluate.score import GROUPS, UNITS

MM = metrics.MM
DETECT_MIN_CONF = 0.2
# A foot touches the ground when its lowest point is within this of the ground (m).
CONTACT_M = 0.05
# Penetration deeper than this (m) counts a frame as "under the ground".
PENETRATION_M = 0.02
# The lowest foot points span an area (not a line or a spot) when their second principal
# spread exceeds this (m); only then is the ground's tilt fitted rather than taken from the body.
PLANE_SPREAD_M = 0.10
# A fitted ground whose normal is further than this from the body's up is not believed.
PLANE_MAX_TILT_DEG = 30.0

REPROJ_GROUPS: dict[str, tuple[str, ...]] = {
    "body": ("body",),
    "hands": ("L_hand", "R_hand"),
    "feet": ("L_foot", "R_foot"),
    "face": ("face",),
}
_B = {n: INDEX[f"body/{n}"] for n in skeleton.BODY_KEYPOINTS}
# Bones whose length a rigid skeleton keeps: (a, b) standard-layout indices.
BONES: dict[str, tuple[int, int]] = {
    "R_upper_arm": (_B["R_shoulder"], _B["R_elbow"]),
    "R_forearm": (_B["R_elbow"], _B["R_wrist"]),
    "L_upper_arm": (_B["L_shoulder"], _B["L_elbow"]),
    "L_forearm": (_B["L_elbow"], _B["L_wrist"]),
    "R_thigh": (_B["R_hip"], _B["R_knee"]),
    "R_shin": (_B["R_knee"], _B["R_ankle"]),
    "L_thigh": (_B["L_hip"], _B["L_knee"]),
    "L_shin": (_B["L_knee"], _B["L_ankle"]),
    "shoulders": (_B["R_shoulder"], _B["L_shoulder"]),
    "hips": (_B["R_hip"], _B["L_hip"]),
}
FEET: dict[str, tuple[int, ...]] = {
    side: (_B[f"{side}_ankle"],)
    + tuple(range(SLICES[f"{side}_foot"].start, SLICES[f"{side}_foot"].stop))
    for side in ("L", "R")
}


@dataclass(frozen=True)
class Spread:
    """Median and 90th percentile of a set of values, and how many there were."""

    median: float = float("nan")
    p90: float = float("nan")
    count: int = 0


def spread(values: np.ndarray) -> Spread:
    """:class:`Spread` of the finite entries of ``values`` (any shape)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Spread()
    return Spread(float(np.median(v)), float(np.percentile(v, 90)), int(v.size))


def reprojection(
    projected: np.ndarray, detected: np.ndarray, conf: np.ndarray, valid: np.ndarray
) -> dict[str, Spread]:
    """2D distance (px) between the model's projection ``(F, K, 2)`` and the detections
    ``(F, K, 2)`` where detect's confidence ``(F, K)`` >= 0.2 and the model point is
    ``valid (F, K)``; per group of :data:`REPROJ_GROUPS`."""
    d = np.linalg.norm(projected - detected, axis=-1)
    ok = valid & (conf >= DETECT_MIN_CONF) & np.isfinite(d)
    out = {}
    for group, parts in REPROJ_GROUPS.items():
        cols = np.concatenate([np.arange(SLICES[p].start, SLICES[p].stop) for p in parts])
        out[group] = spread(np.where(ok[:, cols], d[:, cols], np.nan))
    return out


def root_relative_acceleration(points: np.ndarray, valid: np.ndarray) -> dict[str, float]:
    """Mean norm of the second finite difference of root-relative keypoints, mm/frame²,
    per group of :data:`monocap.evaluate.score.GROUPS` (roots as in ``score.UNITS``);
    NaN where no three consecutive valid frames exist."""
    out = {}
    for group, units in GROUPS.items():
        vals = []
        for name in units:
            u = UNITS[name]
            cols = list(u.root) + list(u.points)
            nr = len(u.root)
            pts = metrics.root_align(np.nan_to_num(points[:, cols]), tuple(range(nr)))[:, nr:]
            ok = valid[:, list(u.points)] & valid[:, list(u.root)].all(axis=1)[:, None]
            n = int((ok[:-2] & ok[1:-1] & ok[2:]).sum()) if len(ok) >= 3 else 0
            vals.append((metrics.jitter(pts, ok), n))
        total = sum(n for v, n in vals if n and np.isfinite(v))
        out[group] = (
            float(sum(v * n for v, n in vals if n and np.isfinite(v)) / total)
            if total
            else float("nan")
        )
    return out


def bone_lengths(points: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Length of each bone of :data:`BONES` per frame: ``(F, B)`` metres, NaN where invalid."""
    out = np.full((points.shape[0], len(BONES)), np.nan)
    for b, (i, j) in enumerate(BONES.values()):
        ok = valid[:, i] & valid[:, j]
        out[ok, b] = np.linalg.norm(points[ok, i] - points[ok, j], axis=-1)
    return out


def bone_spread(points: np.ndarray, valid: np.ndarray) -> dict[str, float]:
    """Standard deviation over the sequence of each bone's length, mm (NaN with < 2 frames)."""
    lengths = bone_lengths(points, valid)
    out = {}
    for b, name in enumerate(BONES):
        v = lengths[:, b][np.isfinite(lengths[:, b])]
        out[name] = float(MM * v.std()) if v.size >= 2 else float("nan")
    return out


@dataclass(frozen=True)
class Ground:
    """The plane ``normal . x = offset``: ``normal (3,)`` unit, pointing up (camera
    coordinates), ``offset`` metres; ``method`` says how the tilt was found:
    ``plane`` (fitted through the lowest foot points), ``body`` (the body's median up:
    the lowest points did not span an area) or ``camera`` (no body: the camera's -y)."""

    normal: np.ndarray
    offset: float
    method: str
    points: int


def body_up(points: np.ndarray, valid: np.ndarray) -> np.ndarray | None:
    """Median direction mid-hip -> neck over the valid frames, unit ``(3,)``, or None."""
    hips = [_B["R_hip"], _B["L_hip"]]
    ok = valid[:, hips].all(axis=1) & valid[:, _B["neck"]]
    if not ok.any():
        return None
    v = points[ok, _B["neck"]] - points[ok][:, hips].mean(axis=1)
    v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
    m = np.median(v, axis=0)
    n = np.linalg.norm(m)
    return m / n if n > 1e-9 else None


def lowest_foot_points(
    points: np.ndarray, valid: np.ndarray, up: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the foot point (ankles, toes, heels) lowest along ``up``: its standard
    index ``(F,)`` (-1: none) and position ``(F, 3)`` metres (NaN: none)."""
    cols = np.array(FEET["L"] + FEET["R"])
    h = np.where(valid[:, cols], points[:, cols] @ up, np.inf)
    best = np.argmin(h, axis=1)
    have = np.isfinite(h[np.arange(len(h)), best])
    index = np.where(have, cols[best], -1)
    pos = np.full((len(h), 3), np.nan)
    pos[have] = points[np.flatnonzero(have), index[have]]
    return index, pos


def ground_plane(points: np.ndarray, valid: np.ndarray) -> Ground | None:
    """The sequence's ground, from the lowest foot point of each frame (None: no feet).

    The tilt: a plane fitted (least squares, then refitted on the points within 3 robust
    standard deviations) through the lowest points when they span an area
    (:data:`PLANE_SPREAD_M`) and the plane is within :data:`PLANE_MAX_TILT_DEG` of the body's
    up; otherwise the body's median up. The height: the median of the lowest points along
    the normal, i.e. the ground is where the lowest foot is in a typical frame.
    """
    up = body_up(points, valid)
    method = "body"
    if up is None:
        up, method = np.array([0.0, -1.0, 0.0]), "camera"
    _, low = lowest_foot_points(points, valid, up)
    low = low[np.isfinite(low).all(axis=1)]
    if len(low) == 0:
        return None
    normal = up
    if len(low) >= 3:
        keep = np.ones(len(low), bool)
        for _ in range(2):
            c = low[keep] - low[keep].mean(axis=0)
            _, sv, vt = np.linalg.svd(c, full_matrices=False)
            if sv[1] / np.sqrt(keep.sum()) < PLANE_SPREAD_M:
                break
            n = vt[2] * np.sign(vt[2] @ up)
            if np.degrees(np.arccos(np.clip(n @ up, -1, 1))) > PLANE_MAX_TILT_DEG:
                break
            normal, method = n, "plane"
            r = (low - low[keep].mean(axis=0)) @ n
            mad = 1.4826 * np.median(np.abs(r[keep] - np.median(r[keep])))
            keep = np.abs(r) <= max(3.0 * mad, 0.01)
    return Ground(normal, float(np.median(low @ normal)), method, int(len(low)))


@dataclass(frozen=True)
class FootFigures:
    """Foot skating: mean horizontal speed of the foot holding the body's lowest point while
    it touches the ground (within :data:`CONTACT_M`), mm/frame and m/s (NaN without fps),
    over ``contact_steps`` frame steps; ground penetration: mean depth of the lowest foot
    point below the ground over all frames with feet (mm), its maximum, and the share of
    those frames deeper than :data:`PENETRATION_M`."""

    skate_mm_per_frame: float = float("nan")
    skate_m_per_s: float = float("nan")
    contact_steps: int = 0
    penetration_mm: float = float("nan")
    penetration_max_mm: float = float("nan")
    frames_under: float = float("nan")
    ground_method: str = "none"


def foot_figures(
    points: np.ndarray, valid: np.ndarray, ground: Ground | None, fps: float
) -> FootFigures:
    """:class:`FootFigures` of ``points (F, K, 3)`` on ``ground``; ``fps`` 0 when unknown."""
    if ground is None:
        return FootFigures()
    n = ground.normal
    index, low = lowest_foot_points(points, valid, n)
    height = low @ n - ground.offset  # (F,), NaN without feet
    have = np.isfinite(height)
    depth = np.maximum(0.0, -height[have])
    speeds = []
    for f in range(len(index) - 1):
        k = index[f]
        if k < 0 or not valid[f + 1, k] or height[f] > CONTACT_M:
            continue
        v = points[f + 1, k] - points[f, k]
        speeds.append(np.linalg.norm(v - (v @ n) * n))
    skate = float(MM * np.mean(speeds)) if speeds else float("nan")
    return FootFigures(
        skate_mm_per_frame=skate,
        skate_m_per_s=skate * fps / MM if fps > 0 else float("nan"),
        contact_steps=len(speeds),
        penetration_mm=float(MM * depth.mean()) if depth.size else float("nan"),
        penetration_max_mm=float(MM * depth.max()) if depth.size else float("nan"),
        frames_under=float((depth > PENETRATION_M).mean()) if depth.size else float("nan"),
        ground_method=ground.method,
    )
