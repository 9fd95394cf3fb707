"""Other people masked out of a crop before the landmark network searches it (docs/multi.md).

Where two people overlap in the image, the pose landmark network, given the crop of one,
may return the other (the more complete person in it) or a mixture of both: a head of one
and the legs of the other. Two crops then claim one person and the tracker loses the other
(Pose2Sim cam03, where the man walks in front of the woman). So the crop of a person is
searched in an image where the **other people's bodies are painted over**: their capsules
(the skeleton segments of :mod:`monocap.track.visibility`, each ``MASK_RADIUS`` of that
person's size wide on either side), filled with the mean colour of the frame. The searched
person's own body (where it is known: a tracked person's last keypoints) is never painted,
even where another body crosses it, since the nearer of the two is in view there.

Pure functions; images are copied, never changed in place.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np

from monocap.track.visibility import keypoint_box, segments

# Half the width of a masked limb (fraction of the person's size, the longer side of its
# keypoint box): wider than visibility's LIMB_RADIUS, since the mask is drawn from the
# previous frame's keypoints (the person moved since) and must cover flesh and clothes.
MASK_RADIUS = 0.08
# The searched person's own body is kept this much wider still, so that a limb which moved
# since the last frame stays in view.
KEEP_RADIUS = 0.10


def body_mask(
    person: Mapping[str, np.ndarray], shape: tuple[int, int], radius: float
) -> np.ndarray:
    """``(H, W) bool``: the person's capsules (``radius`` times its size on either side of
    each segment), drawn into an image of ``shape`` (H, W); all False without a box."""
    mask = np.zeros(shape, np.uint8)
    box = keypoint_box(person)
    if box is None:
        return mask.astype(bool)
    size = max(float(box[2] - box[0]), float(box[3] - box[1]), 1.0)
    thick = max(int(round(2 * radius * size)), 1)
    for a, b in segments(person):
        pa = (int(round(a[0])), int(round(a[1])))
        pb = (int(round(b[0])), int(round(b[1])))
        cv2.line(mask, pa, pb, 1, thick, cv2.LINE_8)
    return mask.astype(bool)


def mask_others(
    image: np.ndarray,
    others: Sequence[Mapping[str, np.ndarray]],
    own: Mapping[str, np.ndarray] | None = None,
) -> np.ndarray:
    """A copy of ``image`` (BGR uint8 ``(H, W, 3)``) with the bodies of ``others`` painted in
    the frame's mean colour, except where ``own``'s body (widened by ``KEEP_RADIUS``) is.
    Returns ``image`` itself when nothing is to be painted."""
    shape = image.shape[:2]
    hide = np.zeros(shape, bool)
    for person in others:
        hide |= body_mask(person, shape, MASK_RADIUS)
    if own is not None and hide.any():
        hide &= ~body_mask(own, shape, KEEP_RADIUS)
    if not hide.any():
        return image
    out = image.copy()
    out[hide] = image.reshape(-1, image.shape[2]).mean(axis=0).round().astype(image.dtype)
    return out
