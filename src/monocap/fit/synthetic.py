"""Measurements made from the body model with known parameters (tests, benchmark, eval).

Keypoints are the model's, projected with the full perspective camera; POFs are the
model's exact part directions. Noise, when asked for, is Gaussian on the pixels and a tilt
of fixed angle in a random direction on each POF; ``drop`` removes a random fraction of the
keypoints (confidence 0) together with the POFs of the parts that touch them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from monocap.body.model import BodyParams
from monocap.fit import projection, terms
from monocap.fit.measurements import PART_GROUPS, Keypoints2D, Measurements, Orientations
from monocap.fit.model import KeypointModel


def tilt(dirs: np.ndarray, degrees: float, rng: np.random.Generator) -> np.ndarray:
    """Each unit vector of ``dirs`` (P, 3) turned by ``degrees`` in a random direction."""
    if degrees == 0:
        return dirs.copy()
    rand = rng.normal(size=dirs.shape)
    perp = rand - np.sum(rand * dirs, axis=1, keepdims=True) * dirs
    perp /= np.linalg.norm(perp, axis=1, keepdims=True)
    a = np.deg2rad(degrees)
    return np.cos(a) * dirs + np.sin(a) * perp


def synthetic_measurements(
    model: KeypointModel,
    params: BodyParams,
    intrinsics: tuple[float, float, float, float],
    rng: np.random.Generator | None = None,
    noise_px: float = 0.0,
    noise_deg: float = 0.0,
    drop: float = 0.0,
    groups: Sequence[str] | None = None,
    pof_groups: Sequence[str] | None = None,
) -> Measurements:
    """Measurements of ``params`` seen by a pinhole camera (fx, fy, cx, cy) pixels.

    ``groups`` / ``pof_groups``: the keypoint / POF groups to include (default all the
    model has). Confidences are 1 for kept keypoints and parts, 0 for dropped ones.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    pts = model.keypoints(params)
    uv_all = projection.perspective(pts, *intrinsics).uv
    groups = model.groups if groups is None else tuple(groups)
    pof_groups = (
        tuple(g for g in PART_GROUPS if g in model.slices)
        if pof_groups is None
        else tuple(pof_groups)
    )
    kps, pofs = {}, {}
    kept: dict[str, np.ndarray] = {}
    for g in model.groups:
        rows = model.slices[g]
        n = rows.stop - rows.start
        keep = rng.random(n) >= drop
        kept[g] = keep
        if g not in groups:
            continue
        uv = uv_all[rows] + rng.normal(size=(n, 2)) * noise_px
        kps[g] = Keypoints2D(uv, keep.astype(np.float64))
    for g in pof_groups:
        parts = PART_GROUPS[g]
        dirs, _ = terms.unit_directions(pts[model.slices[g]], parts)
        keep = kept[g][parts[:, 0]] & kept[g][parts[:, 1]]
        pofs[g] = Orientations(tilt(dirs, noise_deg, rng), keep.astype(np.float64))
    return Measurements(kps, pofs)
