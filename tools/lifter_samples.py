"""Training and evaluation samples of the lifter (numpy only; tools/train_lifter.py has the
recipe in its docstring): windows of posed CMU keypoints, random cameras, the detector's noise.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from monocap.lift import normalise as nz

K, P = nz.N_KEYPOINTS, nz.N_PARTS
SMALL_TOES = [nz.KEYPOINT_NAMES.index("L_small_toe"), nz.KEYPOINT_NAMES.index("R_small_toe")]
LEGS = [nz.KEYPOINT_NAMES.index(n) for n in ("R_knee", "L_knee")]
FEET = [nz.KEYPOINT_NAMES.index(n) for n in ("R_ankle", "L_ankle")] + list(range(18, 24))
# The keypoints of the legs, both sides (a legs-only left/right confusion swaps these).
LEG_SIDE = np.array(LEGS + FEET, dtype=np.int64)


class Pieces:
    """The posed keypoints of one split: frames (F, K, 3) metres and piece bounds."""

    def __init__(self, path: Path) -> None:
        with np.load(path, allow_pickle=False) as d:
            self.points = (d["offsets"].astype(np.float32) + d["root"][:, None, :]).astype(
                np.float32
            )
            self.starts = d["starts"].astype(np.int64)
        lengths = np.diff(self.starts)
        self.piece_of = np.repeat(np.arange(len(lengths)), lengths)
        self.n = len(self.points)

    def windows(self, rng: np.random.Generator, n: int, window: int) -> tuple[np.ndarray, ...]:
        """``n`` windows (n, T, K, 3) model axes, their in-piece mask (n, T), centre frames."""
        centre = rng.integers(0, self.n, n)
        piece = self.piece_of[centre]
        lo, hi = self.starts[piece], self.starts[piece + 1] - 1
        rate = rng.uniform(0.4, 1.25, n)
        t = centre[:, None] + nz.window_offsets(window)[None, :] * rate[:, None]
        inside = (t >= lo[:, None]) & (t <= hi[:, None])
        t = np.clip(t, lo[:, None], hi[:, None])
        f0 = np.floor(t).astype(np.int64)
        f1 = np.minimum(f0 + 1, hi[:, None])
        a = (t - f0)[..., None, None].astype(np.float32)
        pts = (1 - a) * self.points[f0] + a * self.points[f1]
        return pts, inside, centre


def random_cameras(rng: np.random.Generator, target: np.ndarray) -> np.ndarray:
    """World-to-camera transforms ``(n, 3, 4)`` looking near ``target (n, 3)`` (model axes:
    y down), OpenCV camera axes."""
    n = len(target)
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.radians(rng.uniform(-10, 40, n))
    dist = np.exp(rng.uniform(np.log(1.8), np.log(10.0), n))
    # Direction from the person to the camera: up is -y in the model's axes.
    d = np.stack([np.cos(el) * np.sin(az), -np.sin(el), np.cos(el) * np.cos(az)], axis=1)
    aim = target + rng.normal(0, 1, (n, 3)) * np.array([0.15, 0.25, 0.15])
    centre = aim + dist[:, None] * d
    z = -d
    down = np.array([0.0, 1.0, 0.0])
    y = down - (z @ down)[:, None] * z
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    rot = np.stack([x, y, z], axis=1)  # rows: camera axes in the world
    roll = np.radians(rng.normal(0, 4, n))
    c, s = np.cos(roll), np.sin(roll)
    rz = np.zeros((n, 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1
    rot = rz @ rot
    t = -np.einsum("nab,nb->na", rot, centre)
    return np.concatenate([rot, t[:, :, None]], axis=2)


class NoiseModel:
    """The detector's 2D errors (tools/detector_noise.json), in box units."""

    def __init__(
        self,
        path: Path,
        exact_fraction: float = 0.2,
        levels: tuple[float, float] = (0.5, 2.5),
        failures: bool = True,
        swaps: bool = True,
    ) -> None:
        """``exact_fraction`` of the windows stay exact; the others get the measured errors
        times a level drawn log-uniformly from ``levels`` (training: 0.2, 0.5-2.5, as the
        errors measured on the validation renders are 1-2 times the model's; the evaluation
        of the noise model: 0, 1-1). ``failures``: also the measured failure modes (runs of
        left/right-swapped frames, legs-only swaps, image borders cutting the person); ``swaps``
        False leaves the two kinds of swaps out of them."""
        self.exact_fraction = float(exact_fraction)
        self.levels = levels
        self.failures = bool(failures)
        self.swaps = bool(swaps)
        data = json.loads(Path(path).read_text())
        rows = [data["per_keypoint"][n] for n in nz.KEYPOINT_NAMES]
        med = np.array([r["error_median"] or 0.02 for r in rows])
        self.sigma = med / math.sqrt(2 * math.log(2))  # median radius of a 2D Gaussian
        self.dropout = np.array(
            [max(r["dropout_visible"] or 0.0, 0.01) if r["n"] else 1.0 for r in rows]
        )
        self.swap = float(np.mean(list(data["swap"].values()))) if data["swap"] else 0.0

    def apply(
        self, rng: np.random.Generator, uv: np.ndarray, box: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Noisy ``uv (n, T, K, 2)`` and confidences ``(n, T, K)``; ``box (n,)`` box sides."""
        n, t, k, _ = uv.shape
        level = np.exp(rng.uniform(np.log(self.levels[0]), np.log(self.levels[1]), n))
        exact = rng.random(n) < self.exact_fraction
        level[exact] = 0.0
        sig = self.sigma[None, None, :] * (level * box)[:, None, None]
        # Confidence: mostly near 1; a low one goes with a larger error.
        low = rng.random((n, t, k)) < 0.12
        conf = np.where(low, rng.uniform(0.2, 0.9, (n, t, k)), rng.uniform(0.9, 1.0, (n, t, k)))
        conf[exact] = 1.0
        sig = sig * (1.0 + 2.0 * (1.0 - conf))
        shared = rng.normal(0, 1, (n, 1, k, 2)) * np.sqrt(0.5)
        own = rng.normal(0, 1, (n, t, k, 2)) * np.sqrt(0.5)
        noisy = uv + (shared + own) * sig[..., None]
        # Outliers: 2 % of detections land 0.05-0.25 box away.
        out = (rng.random((n, t, k)) < 0.02) & ~exact[:, None, None]
        ang = rng.uniform(0, 2 * np.pi, (n, t, k))
        rad = rng.uniform(0.05, 0.25, (n, t, k)) * box[:, None, None]
        jump = np.stack([np.cos(ang), np.sin(ang)], -1) * rad[..., None]
        noisy = np.where(out[..., None], noisy + jump, noisy)
        noisy, conf = self._swaps(rng, noisy, conf, exact)
        # Dropout: single keypoints, whole frames, the legs (upper-body shots).
        drop = rng.random((n, t, k)) < self.dropout[None, None, :] * (1 - exact[:, None, None])
        drop |= (rng.random((n, t)) < 0.04)[..., None]
        legs = rng.random(n) < 0.04
        feet = (rng.random(n) < 0.04) | legs
        drop[:, :, LEGS] |= legs[:, None, None]
        drop[:, :, FEET] |= feet[:, None, None]
        if self.failures:
            drop |= border_cut(rng, noisy, ~exact)
        drop[:, :, SMALL_TOES] = True  # the default detector has no small toe
        conf = np.where(drop, 0.0, conf)
        noisy = np.where(drop[..., None], np.nan, noisy)
        return noisy, conf

    def _swaps(
        self, rng: np.random.Generator, uv: np.ndarray, conf: np.ndarray, exact: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Left/right confusions as measured on the validation renders (docs/lifter.md): the
        detector takes a person for one facing the other way, all keypoints swapped, for runs
        of frames (4-18 frames in 36 on front views); rarer single frames and legs alone."""
        n, t = uv.shape[:2]
        swap = rng.random((n, t)) < max(self.swap, 0.01)
        run = (rng.random(n) < (0.08 if self.failures and self.swaps else 0.0)) & ~exact
        a = rng.integers(0, t, n)
        b = np.minimum(a + rng.integers(1, t + 1, n), t)
        frames = np.arange(t)[None, :]
        swap |= run[:, None] & (frames >= a[:, None]) & (frames < b[:, None])
        swap &= ~exact[:, None]
        uv = np.where(swap[..., None, None], uv[:, :, nz.MIRROR], uv)
        conf = np.where(swap[..., None], conf[:, :, nz.MIRROR], conf)
        legs = (rng.random((n, t)) < (0.02 if self.failures and self.swaps else 0.0)) & ~exact[
            :, None
        ]
        perm = np.arange(K)
        perm[LEG_SIDE] = nz.MIRROR[LEG_SIDE]
        uv = np.where(legs[..., None, None], uv[:, :, perm], uv)
        conf = np.where(legs[..., None], conf[:, :, perm], conf)
        return uv, conf


def border_cut(rng: np.random.Generator, uv: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Keypoints outside a random image border ``(n, T, K) bool``: for upper-body shots and
    people at the image's edge (the runtime masks detections outside the image).

    ``uv (n, T, K, 2)`` the detections (normalised image coordinates); ``allowed (n,)`` the
    windows that may be cut. One window in six is cut at the bottom, between the shoulders and
    the feet of the centre frame's box (fixed in the image for the whole window); one in
    twenty-five on a side, one in fifty at the top.
    """
    n, t = uv.shape[:2]
    mid = uv[:, t // 2, :18]
    lo, hi = np.nanmin(mid, axis=1), np.nanmax(mid, axis=1)
    size = hi - lo
    cut = np.zeros(uv.shape[:3], dtype=bool)
    with np.errstate(invalid="ignore"):
        bottom = allowed & (rng.random(n) < 1 / 6)
        y = lo[:, 1] + size[:, 1] * rng.uniform(0.25, 1.0, n)
        cut |= bottom[:, None, None] & (uv[..., 1] > y[:, None, None])
        side = allowed & (rng.random(n) < 1 / 25)
        x = lo[:, 0] + size[:, 0] * rng.uniform(0.2, 0.8, n)
        right = rng.random(n) < 0.5
        beyond = np.where(
            right[:, None, None], uv[..., 0] > x[:, None, None], uv[..., 0] < x[:, None, None]
        )
        cut |= side[:, None, None] & beyond
        top = allowed & (rng.random(n) < 1 / 50)
        y = lo[:, 1] + size[:, 1] * rng.uniform(0.0, 0.3, n)
        cut |= top[:, None, None] & (uv[..., 1] < y[:, None, None])
    return cut


def normalised_batch(xy: np.ndarray, conf: np.ndarray, truth: np.ndarray) -> dict[str, np.ndarray]:
    """Network inputs and targets of ``n`` windows, through the runtime's normalisation.

    ``xy (n, T, K, 2)`` normalised image coordinates (unit focal length, principal point 0),
    ``conf (n, T, K)``, ``truth (n, K, 3)`` the centre frame's keypoints in camera
    coordinates (metres); targets are expressed in each window's virtual camera.
    """
    window_in, log_scale, rot, ok = nz.normalise(xy, conf, np.array([1.0, 1.0, 0.0, 0.0]))
    target = np.einsum("nab,nkb->nka", rot, truth)
    return {
        "window": window_in,
        "log_scale": log_scale,
        "dirs": nz.part_directions(target).astype(np.float32),
        "keypoints": nz.root_relative(target).astype(np.float32),
        "ok": ok,
    }


def make_batch(
    pieces: Pieces,
    noise: NoiseModel | None,
    rng: np.random.Generator,
    n: int,
    window: int,
) -> dict[str, np.ndarray]:
    """One batch: network inputs and targets in the virtual camera (see module docstring)."""
    pts, inside, _ = pieces.windows(rng, n, window)
    mirror = rng.random(n) < 0.5
    pts = np.where(mirror[:, None, None, None], pts[:, :, nz.MIRROR] * [-1, 1, 1], pts)
    mid = window // 2
    root = pts[:, mid][:, list(nz.ROOT_KEYPOINTS)].mean(axis=1)
    cam = random_cameras(rng, root)
    pc = np.einsum("nab,ntkb->ntka", cam[:, :, :3], pts) + cam[:, None, None, :, 3]
    uv = pc[..., :2] / np.maximum(pc[..., 2:], 0.1)
    lo, hi = uv[:, mid, :18].min(axis=1), uv[:, mid, :18].max(axis=1)
    box = (hi - lo).max(axis=1)
    if noise is None:
        conf = np.ones(uv.shape[:3])
        conf[:, :, SMALL_TOES] = 0.0
    else:
        uv, conf = noise.apply(rng, uv, box)
    conf = np.where(inside[..., None], conf, 0.0)
    return normalised_batch(uv, conf, pc[:, mid])


class Detected:
    """Windows of real detections (``tools/lifter_detected.py pack``): per frame the detected
    ``uv (F, K, 2)`` pixels, ``conf (F, K)`` (outside the image zeroed), the true keypoints
    ``truth (F, K, 3)`` camera axes metres; per sequence the intrinsics and frame bounds."""

    def __init__(self, path: Path) -> None:
        with np.load(path, allow_pickle=False) as d:
            self.uv = d["uv"].astype(np.float64)
            self.conf = d["conf"].astype(np.float64)
            self.truth = d["truth"].astype(np.float64)
            self.intrinsics = d["intrinsics"].astype(np.float64)
            self.starts = d["starts"].astype(np.int64)
        self.seq_of = np.repeat(np.arange(len(self.starts) - 1), np.diff(self.starts))
        self.n = len(self.uv)
        self.sequences = len(self.starts) - 1

    def batch(
        self,
        rng: np.random.Generator | None,
        n: int,
        window: int,
        centre: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """``n`` windows as :func:`make_batch` gives them, at random centre frames (or the
        frames ``centre (n,)``), the window's frames consecutive video frames as fit reads
        them (beyond the sequence: masked). With ``rng``, half are mirror images (about the
        principal point: u -> 2 cx - u, left and right swapped, x negated in 3D) and each is
        rolled about the optical axis by N(0, 4 deg), the detections and the truth alike;
        without, none is changed (evaluation)."""
        if centre is None:
            centre = rng.integers(0, self.n, n)
        n = len(centre)
        seq = self.seq_of[centre]
        lo, hi = self.starts[seq], self.starts[seq + 1] - 1
        idx = centre[:, None] + nz.window_offsets(window)[None, :]
        inside = (idx >= lo[:, None]) & (idx <= hi[:, None])
        idx = np.clip(idx, lo[:, None], hi[:, None])
        intr = self.intrinsics[seq]
        # Pixels to normalised image coordinates: the augmentations act on those.
        xy = (self.uv[idx] - intr[:, None, None, 2:]) / intr[:, None, None, :2]
        conf = np.where(inside[..., None], self.conf[idx], 0.0)
        truth = self.truth[centre]
        if rng is not None:
            mirror = rng.random(n) < 0.5
            roll = np.radians(rng.normal(0.0, 4.0, n))
            xy, conf, truth = mirror_roll(xy, conf, truth, mirror, roll)
        return normalised_batch(xy, conf, truth)


def mirror_roll(
    xy: np.ndarray, conf: np.ndarray, truth: np.ndarray, mirror: np.ndarray, roll: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same windows seen in a mirror (``mirror (n,) bool``: x negated, left and right
    swapped) and then by a camera rolled by ``roll (n,)`` radians about its optical axis.

    ``xy (n, T, K, 2)`` normalised image coordinates, ``conf (n, T, K)``, ``truth (n, K, 3)``
    camera axes; a point's projection stays its detection's (the test checks it)."""
    flip = np.array([-1.0, 1.0])
    xy = np.where(mirror[:, None, None, None], xy[:, :, nz.MIRROR] * flip, xy)
    conf = np.where(mirror[:, None, None], conf[:, :, nz.MIRROR], conf)
    truth = np.where(mirror[:, None, None], truth[:, nz.MIRROR] * [-1.0, 1.0, 1.0], truth)
    c, s = np.cos(roll), np.sin(roll)
    r2 = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (n, 2, 2)
    xy = np.einsum("nab,ntkb->ntka", r2, xy)
    truth = truth.copy()
    truth[..., :2] = np.einsum("nab,nkb->nka", r2, truth[..., :2])
    return xy, conf, truth


def concat_batches(*batches: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """One batch of several (same keys), in order."""
    return {k: np.concatenate([b[k] for b in batches]) for k in batches[0]}
