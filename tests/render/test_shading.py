"""Vertex normals, Lambert shading and compositing onto a frame."""

from __future__ import annotations

import numpy as np
import trimesh

from monocap.render import Rendered, Window, composite, rasterize, shade_lambert, vertex_normals


def test_vertex_normals_of_a_sphere_are_radial() -> None:
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    n = vertex_normals(m.vertices, m.faces)
    radial = m.vertices / np.linalg.norm(m.vertices, axis=1, keepdims=True)
    assert np.einsum("vk,vk->v", n, radial).min() > 0.999
    lonely = vertex_normals(np.vstack([m.vertices, [[9, 9, 9]]]), m.faces)
    np.testing.assert_array_equal(lonely[-1], 0.0)


def plane(tilt: float) -> tuple[np.ndarray, np.ndarray]:
    """A square facing the camera at 2 m, turned by ``tilt`` radians about the y axis."""
    c, s = np.cos(tilt), np.sin(tilt)
    corners = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]])
    v = np.column_stack([corners[:, 0] * c, corners[:, 1], 2.0 + corners[:, 0] * s])
    return v, np.array([[0, 3, 2], [0, 2, 1]])  # counter-clockwise seen from the camera


def test_lambert_intensity_follows_the_cosine() -> None:
    cam, win = (100.0, 100.0, 32.0, 32.0), (0, 0, 64, 64)
    for tilt, cosine in ((0.0, 1.0), (np.pi / 3, 0.5)):
        v, f = plane(tilt)
        n = vertex_normals(v, f)
        assert n[0, 2] < 0  # towards the camera
        out = shade_lambert(rasterize(v, f, cam, win), f, n, (1.0, 0.5, 0.0), ambient=0.2)
        want = (0.2 + 0.8 * cosine) * np.array([1.0, 0.5, 0.0])
        np.testing.assert_allclose(
            out.rgb[out.mask], np.broadcast_to(want, (out.mask.sum(), 3)), atol=1e-5
        )
        assert (out.rgb[~out.mask] == 0).all()


def test_lambert_with_per_vertex_colours_and_side_light() -> None:
    v, f = plane(0.0)
    cam, win = (100.0, 100.0, 32.0, 32.0), (0, 0, 64, 64)
    colours = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 0, 1.0], [0, 0, 1.0]])
    fr = rasterize(v, f, cam, win)
    out = shade_lambert(fr, f, vertex_normals(v, f), colours, light_dir=(1.0, 0, 0), ambient=0.4)
    # Light grazing the plane: ambient only; the colour blends red (top) to blue (bottom).
    rows = np.nonzero(out.mask.any(axis=1))[0]
    top, bottom = out.rgb[rows[0]][out.mask[rows[0]]], out.rgb[rows[-1]][out.mask[rows[-1]]]
    assert top[:, 0].min() > 0.35 and top[:, 2].max() < 0.05
    assert bottom[:, 2].min() > 0.35 and bottom[:, 0].max() < 0.05


def test_composite_blends_inside_the_mask_only() -> None:
    frame = np.full((20, 30, 3), 100, dtype=np.uint8)
    rgb = np.ones((10, 10, 3), dtype=np.float32)
    mask = np.zeros((10, 10), dtype=bool)
    mask[2:8, 2:8] = True
    out = composite(frame, Rendered(rgb, mask, Window(25, -3, 10, 10)), opacity=0.5, scale=255)
    assert out.dtype == np.uint8 and frame[0, 0, 0] == 100  # input untouched
    region = np.zeros((20, 30), dtype=bool)
    region[0:5, 27:30] = True  # mask rows 2..7 -> frame rows -1..4, cols 27..32 clipped
    np.testing.assert_array_equal(out[region], 178)  # round(0.5 * 100 + 0.5 * 255)
    np.testing.assert_array_equal(out[~region], 100)
    full = composite(frame, Rendered(rgb * 2, mask, Window(0, 0, 10, 10)), scale=255)
    assert full[5, 5, 0] == 255  # clipped, not wrapped
    grey = composite(frame[:, :, 0], Rendered(rgb, mask, Window(0, 0, 10, 10)), scale=50)
    assert grey.shape == (20, 30) and grey[5, 5] == 50 and grey[0, 0] == 100
    outside = composite(frame, Rendered(rgb, mask, Window(40, 40, 10, 10)))
    np.testing.assert_array_equal(outside, frame)
