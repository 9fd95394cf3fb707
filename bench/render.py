"""Rasteriser speed on a person crop of a 720p frame: vectorised against the naive loop.

The mesh is a synthetic "person" of 16 ellipsoids (about 13.5k vertices, 27k triangles, the
size of the body model) standing 3 m from a 1280 x 720 camera, about 250 x 600 pixels tall,
with a per-part uv atlas and a 512 x 512 texture. One core: OpenCV threads are set to 1.
"""

from __future__ import annotations

import time

import cv2
import numpy as np
import trimesh

from monocap.render import (
    composite,
    crop_window,
    extract_texture,
    project_points,
    rasterize,
    rasterize_uv,
    render_textured,
    shade_lambert,
    vertex_normals,
    vertex_visibility,
)
from monocap.render.naive import rasterize_naive

CAMERA = (1000.0, 1000.0, 640.0, 360.0)
FRAME = (1280, 720)

# (centre x, y, z offset in metres, radii x, y, z, icosphere subdivisions)
_PARTS = (
    ((0.0, -0.25, 0.0), (0.17, 0.28, 0.11), 4),  # torso
    ((0.0, -0.72, 0.0), (0.10, 0.12, 0.11), 4),  # head
    ((0.0, 0.08, 0.0), (0.16, 0.10, 0.10), 3),  # pelvis
    ((-0.25, -0.35, 0.0), (0.05, 0.16, 0.05), 3),
    ((0.25, -0.35, 0.0), (0.05, 0.16, 0.05), 3),
    ((-0.30, -0.05, -0.06), (0.04, 0.15, 0.04), 3),
    ((0.30, -0.05, -0.06), (0.04, 0.15, 0.04), 3),
    ((-0.32, 0.16, -0.10), (0.04, 0.08, 0.025), 3),
    ((0.32, 0.16, -0.10), (0.04, 0.08, 0.025), 3),
    ((-0.10, 0.40, 0.0), (0.08, 0.24, 0.08), 3),
    ((0.10, 0.40, 0.0), (0.08, 0.24, 0.08), 3),
    ((-0.10, 0.82, 0.0), (0.06, 0.22, 0.06), 3),
    ((0.10, 0.82, 0.0), (0.06, 0.22, 0.06), 3),
    ((-0.10, 1.05, -0.06), (0.05, 0.03, 0.11), 3),
    ((0.10, 1.05, -0.06), (0.05, 0.03, 0.11), 3),
)


def person_mesh() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices ``(V, 3)`` metres at 3 m, triangles ``(T, 3)``, uv ``(V, 2)`` (atlas tiles)."""
    verts, faces, uvs = [], [], []
    tiles = int(np.ceil(np.sqrt(len(_PARTS))))
    offset = 0
    for n, (centre, radii, sub) in enumerate(_PARTS):
        m = trimesh.creation.icosphere(subdivisions=sub, radius=1.0)
        unit = m.vertices
        verts.append(unit * radii + np.asarray(centre) + [0.0, 0.0, 3.0])
        faces.append(m.faces + offset)
        offset += len(unit)
        u = 0.5 + np.arctan2(unit[:, 2], unit[:, 0]) / (2 * np.pi)
        v = 0.5 - np.arcsin(np.clip(unit[:, 1], -1, 1)) / np.pi
        tile = np.array([n % tiles, n // tiles], dtype=np.float64)
        uvs.append((np.column_stack([u, v]) * 0.96 + 0.02 + tile) / tiles)
    return np.vstack(verts), np.vstack(faces), np.vstack(uvs)


def _ms(fn, repeat: int) -> float:
    fn()  # warm caches and allocators
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def run() -> list[str]:
    cv2.setNumThreads(1)
    v, f, uv = person_mesh()
    win = crop_window(project_points(v, CAMERA), FRAME, margin=4)
    rng = np.random.default_rng(0)
    texture = rng.uniform(0, 255, (512, 512, 3)).astype(np.float32)
    frame = rng.integers(0, 255, (FRAME[1], FRAME[0], 3), dtype=np.uint8)
    fr = rasterize(v, f, CAMERA, win)
    uvf = rasterize_uv(uv, f, texture.shape[:2])
    normals = vertex_normals(v, f)

    t_naive = _ms(lambda: rasterize_naive(v, f, CAMERA, win), repeat=1)
    t_fast = _ms(lambda: rasterize(v, f, CAMERA, win), repeat=15)
    rows = [
        ("rasterize, naive per-triangle loop (baseline)", t_naive),
        ("rasterize, vectorised", t_fast),
        (
            "rasterize, vectorised, back faces culled",
            _ms(lambda: rasterize(v, f, CAMERA, win, cull_backfaces=True), repeat=15),
        ),
        (
            "vertex_visibility (given fragments)",
            _ms(lambda: vertex_visibility(v, CAMERA, fr), repeat=15),
        ),
        (
            "render_textured (incl. rasterize)",
            _ms(lambda: render_textured(v, f, uv, f, texture, CAMERA, win), repeat=10),
        ),
        (
            "rasterize_uv 512x512 (once per model)",
            _ms(lambda: rasterize_uv(uv, f, texture.shape[:2]), repeat=5),
        ),
        (
            "extract_texture 512x512 (given fragments, uv raster)",
            _ms(lambda: extract_texture(frame, v, f, CAMERA, uvf, fragments=fr), repeat=10),
        ),
        (
            "shade_lambert + composite onto the 720p frame",
            _ms(
                lambda: composite(frame, shade_lambert(fr, f, normals), opacity=0.6, scale=255),
                repeat=10,
            ),
        ),
    ]
    lines = [
        "## render: software rasteriser (person crop of a 720p frame)",
        "",
        f"Mesh: {len(v)} vertices, {len(f)} triangles; crop {win.width} x {win.height} px, "
        f"{int(fr.mask.sum())} pixels covered. Median of repeated runs, one core. "
        f"Speed-up of the vectorised rasteriser over the naive loop: {t_naive / t_fast:.0f}x "
        "(budget: 30 ms per crop).",
        "",
        "| step | ms |",
        "|---|---:|",
    ]
    lines += [f"| {name} | {ms:.1f} |" for name, ms in rows]
    return lines
