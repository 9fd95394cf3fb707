"""From the default networks' landmarks to the paper's measurements and maps (pure).

Body: BlazePose's 33 landmarks are mapped onto the paper's COCO-18 keypoints
(:data:`BODY_FROM_BLAZEPOSE`; the neck, which BlazePose lacks, is the midpoint of the
shoulders). Feet: big toe = BlazePose "foot index" (the tip of the foot), heel = heel, small
toe missing. Part orientations come from BlazePose's metric world landmarks, turned into
camera coordinates; S from the network's own heatmap where the joint has a channel, and a
Gaussian at the landmark otherwise; L rasterised from the orientations (see
:mod:`monocap.pof`). Missing points are NaN with confidence 0.
"""

from __future__ import annotations

import numpy as np

from monocap import pof, skeleton
from monocap.detect.geometry import Roi, apply_affine, crop_to_image, invert_affine

MAP_SIZE = 46  # maps are 46 x 46: stride 8 of a 368 crop, as in the paper

# COCO-18 keypoint -> BlazePose landmark index (-1: midpoint of the shoulders 11 and 12).
BODY_FROM_BLAZEPOSE: tuple[int, ...] = (
    0,
    -1,  # nose, neck
    12,
    14,
    16,  # R shoulder, elbow, wrist
    11,
    13,
    15,  # L shoulder, elbow, wrist
    24,
    26,
    28,  # R hip, knee, ankle
    23,
    25,
    27,  # L hip, knee, ankle
    5,
    2,
    8,
    7,  # R eye, L eye, R ear, L ear (eye = BlazePose's eye centre)
)
# (left, right) foot -> BlazePose (big toe, small toe, heel); -1: the network lacks it.
FEET_FROM_BLAZEPOSE: tuple[tuple[int, int, int], ...] = ((31, -1, 29), (32, -1, 30))

BODY_PARTS = skeleton.parts_array(skeleton.BODY_PARTS)
HAND_PARTS = skeleton.parts_array(skeleton.HAND_PARTS)


def _pick(points: np.ndarray, index: tuple[int, ...]) -> np.ndarray:
    """Rows of ``points (33, D)`` by BlazePose index, -1 giving the shoulders' midpoint."""
    mid = (points[11] + points[12]) / 2
    return np.stack([mid if i < 0 else points[i] for i in index])


def body_keypoints(xy: np.ndarray, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(33, 2)`` landmarks and ``(33,)`` confidences -> COCO-18 ``(18, 2)``, ``(18,)``."""
    out_xy = _pick(np.asarray(xy, np.float32), BODY_FROM_BLAZEPOSE)
    c = np.asarray(conf, np.float32)
    neck = min(c[11], c[12])
    out_c = np.array([neck if i < 0 else c[i] for i in BODY_FROM_BLAZEPOSE], np.float32)
    return out_xy.astype(np.float32), out_c


def body_world(world: np.ndarray) -> np.ndarray:
    """``(33, 3)`` BlazePose world landmarks -> ``(18, 3)`` COCO-18 (metres)."""
    return _pick(np.asarray(world, np.float64), BODY_FROM_BLAZEPOSE).astype(np.float32)


def feet_keypoints(xy: np.ndarray, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Feet ``(2, 3, 2)`` (left, right) x (big toe, small toe, heel) and ``(2, 3)``."""
    fxy = np.full((2, 3, 2), np.nan, np.float32)
    fc = np.zeros((2, 3), np.float32)
    for f, idx in enumerate(FEET_FROM_BLAZEPOSE):
        for k, i in enumerate(idx):
            if i >= 0:
                fxy[f, k] = xy[i]
                fc[f, k] = conf[i]
    return fxy, fc


def part_directions(
    points3d: np.ndarray, conf: np.ndarray, parts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unit part vectors parent -> child ``(P, 3)`` and confidence ``(P,)`` (the lower of the
    two joints'; 0 for a degenerate part)."""
    p3 = np.asarray(points3d, np.float64)
    d = p3[parts[:, 1]] - p3[parts[:, 0]]
    n = np.linalg.norm(d, axis=1)
    ok = n > 1e-9
    unit = np.zeros_like(d)
    unit[ok] = d[ok] / n[ok, None]
    c = np.minimum(conf[parts[:, 0]], conf[parts[:, 1]]) * ok
    return unit.astype(np.float32), c.astype(np.float32)


def onto_interpretation_planes(
    direction: np.ndarray,
    xy: np.ndarray,
    conf: np.ndarray,
    parts: np.ndarray,
    k: np.ndarray,
    min_px: float = 4.0,
) -> np.ndarray:
    """Part directions ``(P, 3)`` turned into the plane that their 2D segment sees.

    A bone whose joints project to pixels a and b lies, under perspective, in the plane
    through the camera centre and the rays of a and b. The networks' 2D keypoints are far
    more accurate than the in-image angle of their 3D landmarks (on our synthetic clips the
    forearms' in-image error was 16 degrees), so each direction is projected onto that
    plane, keeping its depth as given; parts under ``min_px`` pixels long, with an
    unconfident joint, or whose projection would point against the 2D segment are kept.
    ``xy`` ``(K, 2)`` pixels, ``conf`` ``(K,)``, ``k`` the ``(3, 3)`` camera matrix.
    """
    d = np.asarray(direction, np.float64)
    rays = np.linalg.solve(k, np.column_stack([xy, np.ones(len(xy))]).T).T  # (K, 3)
    a, b = parts[:, 0], parts[:, 1]
    normal = np.cross(rays[a], rays[b])
    nn = np.linalg.norm(normal, axis=1)
    seg = np.linalg.norm(xy[b] - xy[a], axis=1)
    ok = (nn > 1e-12) & (seg >= min_px) & (conf[a] > 0) & (conf[b] > 0)
    ok &= np.all(np.isfinite(xy[a]) & np.isfinite(xy[b]), axis=1)
    n = np.where(ok[:, None], normal / np.where(nn > 0, nn, 1.0)[:, None], 0.0)
    proj = d - np.sum(d * n, axis=1, keepdims=True) * n
    length = np.linalg.norm(proj, axis=1)
    # Along the plane, the segment's own direction at the parent: ray_b - ray_a.
    along = np.sum(proj * (rays[b] - rays[a]), axis=1) > 0
    ok &= (length > 1e-6) & along
    out = d.copy()
    out[ok] = proj[ok] / length[ok, None]
    return out.astype(np.float32)


def map_to_image(roi: Roi, flip: bool = False) -> np.ndarray:
    """``(2, 3)`` affine from map pixels of a crop of ``roi`` to image pixels."""
    return crop_to_image(roi, MAP_SIZE, MAP_SIZE, flip=flip)


def to_map(affine: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Image pixels ``(K, 2)`` -> map pixels under a map-to-image ``affine``."""
    return apply_affine(invert_affine(affine), xy).astype(np.float32)


def area_matrix(n_in: int, n_out: int) -> np.ndarray:
    """``(n_out, n_in)`` area-resampling weights: output cell i averages the input cells it
    overlaps, by overlap length (both grids tile the same interval)."""
    edges_in = np.arange(n_in + 1) / n_in
    edges_out = np.arange(n_out + 1) / n_out
    lo = np.maximum(edges_out[:-1, None], edges_in[None, :-1])
    hi = np.minimum(edges_out[1:, None], edges_in[None, 1:])
    return (np.clip(hi - lo, 0, None) * n_out).astype(np.float32)


def resample_maps(maps: np.ndarray, size: int = MAP_SIZE) -> np.ndarray:
    """``(C, h, w)`` maps over a crop -> ``(C, size, size)`` over the same crop (area mean)."""
    maps = np.asarray(maps, np.float32)
    ay = area_matrix(maps.shape[1], size)
    ax = area_matrix(maps.shape[2], size)
    return np.matmul(np.matmul(ay, maps), ax.T).astype(np.float32, copy=False)


def body_confidence_maps(heatmap: np.ndarray, map_xy: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """S for the body ``(18, 46, 46) float32``: BlazePose's heatmap channels (resampled) for
    the joints it has, a Gaussian of height ``conf`` at ``map_xy`` for the neck."""
    shape = (MAP_SIZE, MAP_SIZE)
    s = pof.rasterise_heatmaps(map_xy, conf, shape)
    have = [k for k, i in enumerate(BODY_FROM_BLAZEPOSE) if i >= 0]
    channels = [BODY_FROM_BLAZEPOSE[k] for k in have]
    s[have] = resample_maps(heatmap[channels])
    return s


def gaussian_maps(map_xy: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """S as Gaussians at the landmarks ``(K, 46, 46) float32`` (networks without heatmaps)."""
    return pof.rasterise_heatmaps(map_xy, conf, (MAP_SIZE, MAP_SIZE))


def orientation_fields(
    map_xy: np.ndarray, direction: np.ndarray, dir_conf: np.ndarray, parts: np.ndarray
) -> np.ndarray:
    """L ``(3P, 46, 46) float32`` from part directions (parts with confidence 0 stay empty)."""
    return pof.rasterise_pofs(
        map_xy, direction, parts, (MAP_SIZE, MAP_SIZE), valid=np.asarray(dir_conf) > 0
    )
