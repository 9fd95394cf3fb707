"""Procedural appearance for synthetic renders: skin, clothing-like regions, backgrounds.

The body model ships no texture, so one is painted in its UV layout: each triangle takes
the region of the joint that dominates its vertices' skinning (shirt over the torso and
upper arms, trousers over pelvis and legs, shoes, hair over the top and back of the head,
skin elsewhere), a colour drawn per region (skin tones from light to dark, clothes from a
palette), and low-frequency noise so that the surface has texture for optical flow. All
colours are RGB in [0, 1].
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monocap.body import BodyModel, rest_vertices
from monocap.errors import NoFrames, SourceUnreadable
from monocap.io.imagefile import DEFAULT_MAX_PIXELS, header_size
from monocap.render.texture import rasterize_uv

log = logging.getLogger(__name__)

REGIONS: tuple[str, ...] = ("skin", "shirt", "trousers", "shoes", "hair", "eyes")
# Skin tones (sRGB, from light to dark) and clothing colours to draw from.
SKIN_TONES = np.array(
    [
        [0.96, 0.80, 0.69],
        [0.90, 0.72, 0.58],
        [0.80, 0.60, 0.46],
        [0.66, 0.46, 0.33],
        [0.50, 0.34, 0.24],
        [0.36, 0.24, 0.17],
    ]
)
CLOTH_COLOURS = np.array(
    [
        [0.15, 0.25, 0.55],
        [0.60, 0.10, 0.12],
        [0.12, 0.45, 0.22],
        [0.85, 0.85, 0.82],
        [0.20, 0.20, 0.22],
        [0.75, 0.55, 0.20],
        [0.45, 0.30, 0.55],
        [0.35, 0.55, 0.70],
        [0.55, 0.50, 0.42],
        [0.90, 0.45, 0.20],
    ]
)
HAIR_COLOURS = np.array(
    [
        [0.08, 0.06, 0.05],
        [0.25, 0.15, 0.08],
        [0.45, 0.30, 0.15],
        [0.70, 0.55, 0.35],
        [0.35, 0.35, 0.35],
    ]
)


@dataclass(frozen=True)
class Appearance:
    """A painted body: ``texture (Ht, Wt, 3) float32`` in [0, 1], the ``colours (6, 3)`` of
    :data:`REGIONS`, and ``long_sleeves`` / ``shorts`` choices."""

    texture: np.ndarray
    colours: np.ndarray
    long_sleeves: bool
    shorts: bool


def vertex_regions(model: BodyModel, long_sleeves: bool, shorts: bool) -> np.ndarray:
    """Region index (into :data:`REGIONS`) of each vertex: ``(V,) int64``."""
    main = model.skin_index[np.arange(model.n_vertices), np.argmax(model.skin_weight, axis=1)]
    names = np.asarray(model.joint_names)[main]
    base = np.char.partition(names.astype(str), ".")[:, 0]
    region = np.zeros(model.n_vertices, dtype=np.int64)
    shirt = {
        "spine01",
        "spine02",
        "spine03",
        "spine04",
        "spine05",
        "clavicle",
        "shoulder01",
        "upperarm01",
        "upperarm02",
    }
    if long_sleeves:
        shirt |= {"lowerarm01", "lowerarm02"}
    trousers = {"root", "pelvis", "upperleg01", "upperleg02"}
    if not shorts:
        trousers |= {"lowerleg01", "lowerleg02"}
    region[np.isin(base, list(shirt))] = 1
    region[np.isin(base, list(trousers))] = 2
    region[np.isin(base, ["foot"]) | np.char.startswith(base, "toe")] = 3
    region[np.isin(base, ["eye"])] = 5
    # Hair: head vertices above the brows, and behind the ears.
    rest = rest_vertices(model, np.zeros(model.n_shape))
    head = np.isin(base, ["head"])
    if head.any():
        top, bottom = rest[head, 1].min(), rest[head, 1].max()
        front = rest[head, 2].min()
        y, z = rest[:, 1], rest[:, 2]
        hair = head & (
            (y < top + 0.33 * (bottom - top))
            | (z > front + 0.13) & (y < top + 0.6 * (bottom - top))
        )
        region[hair] = 4
    return region


def smooth_noise(shape: tuple[int, int], rng: np.random.Generator, scale: float) -> np.ndarray:
    """Zero-mean, unit-range noise of feature size ``scale`` pixels: ``(H, W) float32``."""
    h, w = shape
    small = rng.standard_normal((max(2, int(h / scale)), max(2, int(w / scale))))
    big = cv2.resize(small.astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
    return big / max(float(np.abs(big).max()), 1e-6)


def paint_texture(model: BodyModel, rng: np.random.Generator, size: int = 512) -> Appearance:
    """A procedural UV texture of ``size`` x ``size`` texels for ``model``."""
    long_sleeves, shorts = bool(rng.random() < 0.5), bool(rng.random() < 0.25)
    colours = np.empty((len(REGIONS), 3))
    colours[0] = SKIN_TONES[rng.integers(len(SKIN_TONES))] * rng.uniform(0.95, 1.05)
    shirt, trousers = rng.choice(len(CLOTH_COLOURS), size=2, replace=False)
    colours[1], colours[2] = CLOTH_COLOURS[shirt], CLOTH_COLOURS[trousers]
    colours[3] = rng.uniform(0.05, 0.5) * np.ones(3)
    colours[4] = HAIR_COLOURS[rng.integers(len(HAIR_COLOURS))]
    colours[5] = (0.12, 0.10, 0.09)
    colours = np.clip(colours, 0.0, 1.0)
    region_v = vertex_regions(model, long_sleeves, shorts)
    # A triangle takes the region most of its corners have (the first corner on a 3-way tie).
    corners = region_v[model.faces]
    tri_region = np.where(corners[:, 1] == corners[:, 2], corners[:, 1], corners[:, 0])
    frags = rasterize_uv(model.uv, model.uv_faces, (size, size))
    texel_region = np.where(frags.tri_id >= 0, tri_region[np.maximum(frags.tri_id, 0)], 0)
    # Texels no triangle covers take skin, then a dilation pads seams (bilinear taps).
    img = colours[texel_region].astype(np.float32)
    coarse = smooth_noise((size, size), rng, 24.0)[:, :, None]
    fine = smooth_noise((size, size), rng, 4.0)[:, :, None]
    amount = np.where(texel_region == 0, 0.06, 0.14)[:, :, None]  # cloth folds > skin pores
    img = img * (1.0 + amount * coarse + 0.5 * amount * fine)
    stripes = (texel_region == 1) & (rng.random() < 0.4)
    if stripes.any():
        rows = (np.arange(size)[:, None] // int(rng.integers(6, 14))) % 2 == 0
        img[stripes & rows] *= 0.75
    covered = (frags.tri_id >= 0).astype(np.uint8)
    grown = cv2.dilate(img, np.ones((5, 5), np.uint8))
    img = np.where(covered[:, :, None] > 0, img, grown)
    return Appearance(np.clip(img, 0.0, 1.0).astype(np.float32), colours, long_sleeves, shorts)


def procedural_background(size: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A random indoor-like backdrop: a wall with texture, a floor, a few blurred shapes.

    size: (W, H). Returns ``(H, W, 3) uint8`` RGB.
    """
    w, h = size
    wall = rng.uniform(0.3, 0.85, size=3)
    floor = rng.uniform(0.2, 0.6, size=3)
    horizon = int(h * rng.uniform(0.55, 0.8))
    img = np.empty((h, w, 3), np.float32)
    img[:horizon] = wall
    img[horizon:] = floor
    # Soft light fall-off across the wall.
    x = np.linspace(-1.0, 1.0, w)[None, :, None]
    img *= 1.0 - 0.15 * rng.uniform(-1, 1) * x
    for _ in range(int(rng.integers(2, 6))):
        # Furniture-like rectangles and picture frames.
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, horizon))
        rw, rh = int(rng.integers(w // 20, w // 4)), int(rng.integers(h // 20, h // 3))
        img[y0 : y0 + rh, x0 : x0 + rw] = rng.uniform(0.1, 0.9, size=3)
    if rng.random() < 0.5:  # floor boards or tiles
        period = int(rng.integers(12, 40))
        lines = (np.arange(w) % period) < 2
        img[horizon:, lines] *= 0.8
    img *= 1.0 + 0.08 * smooth_noise((h, w), rng, 30.0)[:, :, None]
    img += 0.03 * smooth_noise((h, w), rng, 3.0)[:, :, None]
    img = cv2.GaussianBlur(img, (0, 0), 1.2)
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def image_background(path: Path, size: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A random image of the folder ``path``, cropped to the aspect of ``size`` (W, H) and
    resized: ``(H, W, 3) uint8`` RGB."""
    exts = {".png", ".jpg", ".jpeg", ".bmp", ".webp", ".tif", ".tiff"}
    files = sorted(p for p in Path(path).iterdir() if p.suffix.lower() in exts)
    if not files:
        raise NoFrames(f"no images in the background folder {path}")
    choice = files[int(rng.integers(len(files)))]
    size_px = header_size(choice.read_bytes()[:65536])
    if size_px is not None and size_px[0] * size_px[1] > DEFAULT_MAX_PIXELS:
        # Checked before decoding: a small PNG can claim gigabytes of pixels.
        raise SourceUnreadable(f"background image {choice} is {size_px[0]}x{size_px[1]}: too big")
    img = cv2.imread(str(choice), cv2.IMREAD_COLOR)
    if img is None:
        raise SourceUnreadable(f"cannot read background image {choice}")
    w, h = size
    ih, iw = img.shape[:2]
    scale = max(w / iw, h / ih)
    cw, ch = int(np.ceil(w / scale)), int(np.ceil(h / scale))
    x0 = int(rng.integers(0, iw - cw + 1))
    y0 = int(rng.integers(0, ih - ch + 1))
    crop = img[y0 : y0 + ch, x0 : x0 + cw]
    out = cv2.resize(crop, (w, h), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(out, cv2.COLOR_BGR2RGB)
