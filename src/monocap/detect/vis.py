"""``--debug-vis`` overlays: keypoints, skeletons, crop regions and POF arrows on the frame.

An arrow is drawn at the middle of each part with a confident orientation, along the x, y
of its 3D unit vector (so a foreshortened part gets a short arrow); its colour encodes z:
red towards the camera, blue away from it.
"""

from __future__ import annotations

import cv2
import numpy as np

from monocap.detect.measure import BODY_PARTS, HAND_PARTS
from monocap.detect.record import roi_or_none
from monocap.skeleton import Group

_GREEN, _YELLOW, _CYAN, _WHITE = (80, 220, 80), (0, 220, 255), (255, 220, 0), (255, 255, 255)


def _ok(p: np.ndarray) -> bool:
    return bool(np.isfinite(p).all())


def _arrow_colour(z: float) -> tuple[int, int, int]:
    t = float(np.clip((z + 1) / 2, 0, 1))  # -1 (towards camera) .. 1 (away)
    return int(255 * t), 60, int(255 * (1 - t))  # BGR: red near, blue far


def _draw_part(
    img: np.ndarray, rec: dict, prefix: str, parts: np.ndarray, colour: tuple, scale: float
) -> None:
    xy, conf = rec[f"{prefix}_xy"], rec[f"{prefix}_conf"]
    direction, dconf = rec[f"{prefix}_dir"], rec[f"{prefix}_dir_conf"]
    roi = roi_or_none(rec.get(f"{prefix}_roi"))
    if roi is not None:
        cv2.polylines(img, [np.round(roi.corners()).astype(np.int32)], True, colour, 1, cv2.LINE_AA)
    for p, (m, n) in enumerate(parts):
        a, b = xy[m], xy[n]
        if conf[m] > 0.3 and conf[n] > 0.3 and _ok(a) and _ok(b):
            cv2.line(
                img,
                tuple(np.round(a).astype(int)),
                tuple(np.round(b).astype(int)),
                colour,
                1,
                cv2.LINE_AA,
            )
            if dconf[p] > 0.3:
                mid = (a + b) / 2
                tip = mid + scale * direction[p, :2]
                cv2.arrowedLine(
                    img,
                    tuple(np.round(mid).astype(int)),
                    tuple(np.round(tip).astype(int)),
                    _arrow_colour(direction[p, 2]),
                    2,
                    cv2.LINE_AA,
                    tipLength=0.3,
                )
    for k in range(len(xy)):
        if conf[k] > 0.3 and _ok(xy[k]):
            cv2.circle(img, tuple(np.round(xy[k]).astype(int)), 2, colour, -1, cv2.LINE_AA)


def overlay(image: np.ndarray, rec: dict[str, np.ndarray]) -> np.ndarray:
    """A BGR copy of ``image`` with the frame record ``rec`` drawn on it."""
    img = image.copy()
    diag = float(np.hypot(*img.shape[:2]))
    if float(rec["presence"]) <= 0:
        cv2.putText(img, "no person", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, _WHITE, 2)
        return img
    _draw_part(img, rec, "body", BODY_PARTS, _GREEN, 0.04 * diag)
    for side in (Group.L_hand.record_prefix, Group.R_hand.record_prefix):
        if float(rec[f"{side}_presence"]) > 0 and np.isfinite(rec[f"{side}_xy"]).all():
            _draw_part(img, rec, side, HAND_PARTS, _YELLOW, 0.015 * diag)
    for p in rec["face_xy"]:
        if _ok(p):
            cv2.circle(img, tuple(np.round(p).astype(int)), 1, _CYAN, -1, cv2.LINE_AA)
    for p in rec["feet_xy"].reshape(-1, 2):
        if _ok(p):
            cv2.circle(img, tuple(np.round(p).astype(int)), 3, _WHITE, 1, cv2.LINE_AA)
    return img


def write_overlay(path, image: np.ndarray, rec: dict[str, np.ndarray]) -> None:
    """Write :func:`overlay` as a PNG (raises OSError when it cannot be written)."""
    if not cv2.imwrite(str(path), overlay(image, rec)):
        raise OSError(f"cannot write {path}")
