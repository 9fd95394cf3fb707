"""Sampling, UV lookup, textured rendering and texture extraction (round trip)."""

from __future__ import annotations

import cv2
import numpy as np

from monocap.render import (
    Texture,
    extract_texture,
    fill_texture_holes,
    interpolate,
    rasterize,
    rasterize_uv,
    render_textured,
    sample_bilinear,
    uv_to_texel,
)

FRAME = (0, 0, 320, 240)


def test_sample_bilinear_matches_cv2_remap() -> None:
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 255, (30, 40, 3)).astype(np.float32)
    x = rng.uniform(-3, 43, 3000).astype(np.float32)
    y = rng.uniform(-3, 33, 3000).astype(np.float32)
    ref = cv2.remap(img, x[None], y[None], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    # float32 goes through cv2.remap (in rows), float64 and uint8 through the numpy path.
    for image in (img, img.astype(np.float64)):
        got = sample_bilinear(image, x, y)
        assert got.shape == (3000, 3) and got.dtype == np.float32
        np.testing.assert_allclose(got, ref[0], atol=0.05)
        grey = sample_bilinear(image[:, :, 0], x, y)
        assert grey.shape == (3000,)
        np.testing.assert_allclose(grey, ref[0, :, 0], atol=0.05)
    # At pixel centres the samples are the pixels themselves, whatever the dtype.
    u8 = rng.integers(0, 255, (5, 7), dtype=np.uint8)
    yy, xx = np.mgrid[0:5, 0:7]
    np.testing.assert_array_equal(sample_bilinear(u8, xx.ravel(), yy.ravel()), u8.ravel())
    # Midway between two pixels: their mean.
    np.testing.assert_allclose(sample_bilinear(u8, [2.5], [1.0]), u8[1, 2:4].mean(), atol=1e-4)


def test_uv_corners_map_to_texture_image_corners() -> None:
    uv = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5]])
    np.testing.assert_allclose(
        uv_to_texel(uv, (100, 200)), [[-0.5, -0.5], [199.5, 99.5], [99.5, 49.5]]
    )


def test_uv_raster_covers_the_layout_once(sphere) -> None:
    _, f, uv, uvt = sphere
    uvf = rasterize_uv(uv, uvt, (64, 128))
    # The sphere's charts fill the unit square except the pole triangles' corner gaps.
    assert 0.9 < uvf.mask.mean() < 1.0
    t = uvf.tri_id[uvf.mask]
    assert t.min() >= 0 and t.max() < len(f)
    np.testing.assert_allclose(uvf.bary[uvf.mask].sum(axis=1), 1.0, atol=1e-5)
    # Interpolating the uvs at a texel gives back that texel's own position.
    texel = interpolate(uvf, uv_to_texel(uv, (64, 128)), uvt)[uvf.mask]
    rows, cols = np.nonzero(uvf.mask)
    np.testing.assert_allclose(texel, np.column_stack([cols, rows]), atol=5e-3)


def test_render_textured_shows_the_texture(sphere, camera, pattern) -> None:
    v, f, uv, uvt = sphere
    tex = pattern
    out = render_textured(v, f, uv, uvt, tex, camera, FRAME)
    fr = rasterize(v, f, camera, FRAME)
    np.testing.assert_array_equal(out.mask, fr.mask)
    # Independent check: colour at each pixel = texture at its interpolated uv.
    coords = interpolate(fr, uv_to_texel(uv, tex.shape[:2]), uvt)[fr.mask]
    ref = cv2.remap(
        tex,
        coords[None, :, 0].astype(np.float32),
        coords[None, :, 1].astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )[0]
    np.testing.assert_allclose(out.rgb[out.mask], ref, atol=0.5)
    assert (out.rgb[~out.mask] == 0).all()


def test_texture_round_trip(sphere, camera, pattern) -> None:
    v, f, uv, uvt = sphere
    tex = pattern
    image = render_textured(v, f, uv, uvt, tex, camera, FRAME).rgb  # the whole frame
    uvf = rasterize_uv(uv, uvt, tex.shape[:2])
    got = extract_texture(image, v, f, camera, uvf)
    # About the front half of the sphere's surface is seen (less the grazing rim).
    frac = got.mask.sum() / uvf.mask.sum()
    assert 0.3 < frac < 0.5
    err = np.abs(got.image[got.mask] - tex[got.mask])
    assert np.median(err) < 0.5 and np.percentile(err, 90) < 4.0
    # Texels on the far side (surface points with z > centre) are never valid.
    points = interpolate(uvf, v, f)
    assert not got.mask[uvf.mask & (points[:, :, 2] > 2.05)].any()
    # Re-render with the extracted texture: the same image where the texture is valid.
    again = render_textured(v, f, uv, uvt, got, camera, FRAME)
    assert again.mask.sum() > 0.8 * (image.sum(axis=2) > 0).sum()
    diff = np.abs(again.rgb[again.mask] - image[again.mask])
    assert np.median(diff) < 0.5 and np.percentile(diff, 90) < 2.0


def test_occluded_surface_is_not_extracted(sphere, camera, pattern) -> None:
    v, f, uv, uvt = sphere
    tex = pattern
    image = render_textured(v, f, uv, uvt, tex, camera, FRAME).rgb
    uvf = rasterize_uv(uv, uvt, tex.shape[:2])
    # A screen (two triangles at z = 1.5) hides the upper half of the sphere.
    s = np.array([[-1, -1, 1.5], [1, -1, 1.5], [1, 0.0, 1.5], [-1, 0.0, 1.5]])
    verts = np.vstack([v, s])
    faces = np.vstack([f, len(v) + np.array([[0, 2, 1], [0, 3, 2]])])
    fr = rasterize(verts, faces, camera, FRAME)
    got = extract_texture(image, v, f, camera, uvf, fragments=fr)
    free = extract_texture(image, v, f, camera, uvf)
    points = interpolate(uvf, v, f)
    upper = uvf.mask & (points[:, :, 1] < -0.02)
    lower = uvf.mask & (points[:, :, 1] > 0.02)
    assert free.mask[upper].any() and not got.mask[upper].any()
    np.testing.assert_array_equal(got.mask[lower], free.mask[lower])


def test_grazing_faces_are_left_out_by_min_cosine(sphere, camera, pattern) -> None:
    v, f, uv, uvt = sphere
    tex = pattern
    image = render_textured(v, f, uv, uvt, tex, camera, FRAME).rgb
    uvf = rasterize_uv(uv, uvt, tex.shape[:2])
    loose = extract_texture(image, v, f, camera, uvf, min_cosine=0.0)
    strict = extract_texture(image, v, f, camera, uvf, min_cosine=0.5)
    assert strict.mask.sum() < loose.mask.sum()
    assert not (strict.mask & ~loose.mask).any()


def test_fill_texture_holes_grows_one_ring_per_iteration() -> None:
    img = np.zeros((9, 9, 3), dtype=np.float32)
    mask = np.zeros((9, 9), dtype=bool)
    img[4, 4], mask[4, 4] = (10, 20, 30), True
    img[4, 5], mask[4, 5] = (30, 40, 50), True
    one = fill_texture_holes(Texture(img, mask), iterations=1)
    assert one.mask.sum() == 3 * 4 and one.mask[3:6, 3:7].all()
    np.testing.assert_array_equal(one.image[4, 4], (10, 20, 30))  # valid texels keep colour
    np.testing.assert_allclose(one.image[3, 3], (10, 20, 30))
    np.testing.assert_allclose(one.image[3, 4], (20, 30, 40))  # mean of both neighbours
    two = fill_texture_holes(Texture(img, mask), iterations=2)
    assert two.mask.sum() == 5 * 6


def test_extract_from_a_uint8_frame_and_render_with_a_partial_texture(
    sphere, camera, pattern
) -> None:
    v, f, uv, uvt = sphere
    image = render_textured(v, f, uv, uvt, pattern, camera, FRAME).rgb
    frame = np.clip(np.rint(image), 0, 255).astype(np.uint8)  # what a video gives
    uvf = rasterize_uv(uv, uvt, pattern.shape[:2])
    got = extract_texture(frame, v, f, camera, uvf)
    ref = extract_texture(image, v, f, camera, uvf)
    np.testing.assert_array_equal(got.mask, ref.mask)
    assert np.abs(got.image - ref.image).max() <= 0.5 + 1e-3  # only the rounding
    # Invalid texels mask the pixels whose bilinear taps touch them.
    none = Texture(pattern, np.zeros(pattern.shape[:2], dtype=bool))
    assert not render_textured(v, f, uv, uvt, none, camera, FRAME).mask.any()
    left = np.zeros(pattern.shape[:2], dtype=bool)
    left[:, : pattern.shape[1] // 2] = True  # u < 0.5
    half = render_textured(v, f, uv, uvt, Texture(pattern, left), camera, FRAME)
    fr = rasterize(v, f, camera, FRAME)
    u = interpolate(fr, uv, uvt)[:, :, 0]
    assert half.mask[fr.mask & (u < 0.45)].all() and not half.mask[fr.mask & (u > 0.5)].any()
