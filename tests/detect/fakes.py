"""A toy world for the detect pipeline: a white disc is the "person", fake networks find it.

Each fake reads its input tensor like the real network would (it only sees the crop), finds
the disc there and answers with a canonical pose laid out around it in units of the disc's
radius. So the tracker, the crops and every projection back to the image are exercised for
real, and the true image positions are known.
"""

from __future__ import annotations

import numpy as np

from monocap.detect import anchors as anc
from monocap.detect.networks import DefaultNetworks

RADIUS = 12.0  # disc radius in image pixels
SCALE_POINTS = 11.0  # the body scale point sits this many radii above the hip centre

# Canonical 33 BlazePose landmarks, in radii from the hip centre (x right, y down).
POSE = np.zeros((39, 2))
POSE[0] = (0, -11)  # nose
POSE[1:7] = [(-0.3, -11.5), (-0.6, -11.5), (-0.9, -11.5), (0.3, -11.5), (0.6, -11.5), (0.9, -11.5)]
POSE[1:4, 0] *= -1  # left eye (1-3) at image right for a person facing the camera
POSE[4:7, 0] *= -1
POSE[7], POSE[8] = (1.5, -11), (-1.5, -11)  # ears
POSE[9], POSE[10] = (0.5, -10), (-0.5, -10)  # mouth
POSE[11], POSE[12] = (2.5, -8), (-2.5, -8)  # shoulders
POSE[13], POSE[14] = (3.5, -4.5), (-3.5, -4.5)  # elbows
POSE[15], POSE[16] = (4.0, -1.0), (-4.0, -1.0)  # wrists
POSE[17], POSE[18] = (4.6, 0.6), (-4.6, 0.6)  # pinky
POSE[19], POSE[20] = (4.0, 1.0), (-4.0, 1.0)  # index
POSE[21], POSE[22] = (3.6, 0.6), (-3.6, 0.6)  # thumb
POSE[23], POSE[24] = (1.5, 0), (-1.5, 0)  # hips
POSE[25], POSE[26] = (1.6, 4.5), (-1.6, 4.5)  # knees
POSE[27], POSE[28] = (1.7, 9), (-1.7, 9)  # ankles
POSE[29], POSE[30] = (1.7, 9.6), (-1.7, 9.6)  # heels
POSE[31], POSE[32] = (2.2, 10), (-2.2, 10)  # foot index
POSE[33] = (0, 0)  # hip centre
POSE[34] = (0, -SCALE_POINTS)  # body scale point
# World landmarks (metres): the same layout, 8 cm per radius, z alternating to be 3D.
WORLD = np.concatenate([POSE[:33] * 0.08, 0.05 * np.cos(np.arange(33))[:, None]], axis=1)

# Canonical hand in a 224 crop, a left hand seen palm-on: thumb towards crop x+.
HAND = np.array(
    [[112, 170]]
    + [
        [112 + 40 * np.cos(a) * (k + 1) / 4 * 1.0, 170 - 100 * (k + 1) / 4 * np.sin(a) - 20]
        for a in np.radians([20, 60, 90, 120, 150])
        for k in range(4)
    ]
)
HAND_WORLD = np.concatenate([(HAND - HAND[0]) / 224 * 0.15, np.zeros((21, 1))], axis=1)


def scene(width: int, height: int, centre: tuple[float, float] | None) -> np.ndarray:
    """BGR image with the disc at ``centre`` (None: an empty frame)."""
    img = np.zeros((height, width, 3), np.uint8)
    if centre is not None:
        ys, xs = np.mgrid[0:height, 0:width]
        dist = np.hypot(xs - centre[0], ys - centre[1])
        # A linear ramp one pixel wide: the 50% contour is exactly the circle of RADIUS.
        img[:] = (np.clip(RADIUS + 0.5 - dist, 0, 1) * 255).astype(np.uint8)[:, :, None]
    return img


def _find_disc(tensor: np.ndarray, threshold: float) -> tuple[np.ndarray, float] | None:
    """Centroid (crop pixels, centre convention) and radius of the bright disc, or None."""
    img = tensor[0].mean(axis=-1)
    mask = img > threshold
    if mask.sum() < 4:
        return None
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()]), float(np.sqrt(mask.sum() / np.pi))


class FakeDetector:
    def __init__(self) -> None:
        self.anchors = anc.ssd_anchors(anc.POSE_ANCHORS)
        self.calls = 0

    def infer(self, inputs: dict) -> dict:
        self.calls += 1
        boxes = np.zeros((1, len(self.anchors), 12), np.float32)
        scores = np.full((1, len(self.anchors), 1), -20.0, np.float32)
        found = _find_disc(inputs["input_1"], 0.0)
        if found is not None:
            c, r = found
            cn = (c + 0.5) / 224
            i = int(np.argmin(((self.anchors - cn) ** 2).sum(1)))
            a = self.anchors[i]
            kp0 = cn
            kp1 = cn + np.array([0.0, -SCALE_POINTS * r / 224])
            boxes[0, i, :4] = [*(cn - a) * 224, 4 * r, 4 * r]
            boxes[0, i, 4:8] = [*(kp0 - a) * 224, *(kp1 - a) * 224]
            scores[0, i, 0] = 8.0
        return {"Identity": boxes, "Identity_1": scores}


class FakePose:
    """Pose landmark network; ``hidden`` landmark indices get low visibility."""

    def __init__(self, hidden: tuple[int, ...] = ()) -> None:
        self.hidden = hidden

    def infer(self, inputs: dict) -> dict:
        found = _find_disc(inputs["input_1"], 0.5)
        lm = np.zeros((39, 5), np.float32)
        hm = np.full((64, 64, 39), -10.0, np.float32)
        flag = 0.01
        if found is not None:
            c, r = found
            pts = c + 0.5 + POSE * r  # continuous crop coordinates, as the network gives
            lm[:, :2] = pts
            lm[:, 3:] = 6.0
            lm[list(self.hidden), 3] = -6.0
            flag = 0.99
            cells = (np.arange(64) + 0.5)[None, :]
            for j, (x, y) in enumerate(pts / 4.0):
                # A symmetric peak (in logits) centred exactly on the landmark.
                d2 = (cells.T - y) ** 2 + (cells - x) ** 2
                hm[:, :, j] = np.maximum(8.0 - 2.0 * d2, -10.0)
        world = np.zeros((39, 3), np.float32)
        world[:33] = WORLD
        return {
            "Identity": lm.reshape(1, -1),
            "Identity_1": np.array([[flag]], np.float32),
            "Identity_2": np.zeros((1, 256, 256, 1), np.float32),
            "Identity_3": hm[None],
            "Identity_4": world.reshape(1, -1),
        }


class FakeRecrop:
    def infer(self, inputs: dict) -> dict:
        # Centre of the crop, scale point below it: an upright square of 3/4 of the crop.
        return {"output_crop": np.array([[[[128.0, 128.0, 128.0, 224.0]]]], np.float32)}


class FakeHand:
    def __init__(self, score: float = 0.95) -> None:
        self.score = score
        self.seen: list[np.ndarray] = []

    def infer(self, inputs: dict) -> dict:
        self.seen.append(inputs["input_1"])
        lm = np.concatenate([HAND + 0.5, np.zeros((21, 1))], axis=1).astype(np.float32)
        return {
            "Identity": lm.reshape(1, -1),
            "Identity_1": np.array([[self.score]], np.float32),
            "Identity_2": np.array([[0.2]], np.float32),
            "Identity_3": HAND_WORLD.astype(np.float32).reshape(1, -1),
        }


class FakeFace:
    def infer(self, inputs: dict) -> dict:
        g = np.linspace(40, 152, 26)
        xs, ys = np.meshgrid(g, g[:18])
        mesh = np.stack([xs.ravel(), ys.ravel(), np.zeros(468)], axis=1)
        return {
            "conv2d_21": mesh.astype(np.float32).reshape(1, 1, 1, -1),
            "conv2d_31": np.array([[[[5.0]]]], np.float32),
        }


def fake_networks(hidden: tuple[int, ...] = (), hand_score: float = 0.95) -> DefaultNetworks:
    return DefaultNetworks(
        FakeDetector(), FakePose(hidden), FakeRecrop(), FakeHand(hand_score), FakeFace()
    )


def true_pose(centre: tuple[float, float]) -> np.ndarray:
    """Where the fake networks put the 39 landmarks for a disc at ``centre`` (image px)."""
    return np.asarray(centre) + POSE * RADIUS
