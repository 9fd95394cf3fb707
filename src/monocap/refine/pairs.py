"""Texture-consistency correspondences between consecutive frames (the paper's eq. 11-13).

For frames a and b = a + 1, both at their *fitted* pose: frame b's mesh is rendered with
frame a's texture (the paper's synthetic image) and Farneback flow runs from that image to
I_b. The texture is looked up directly: each pixel of b's raster is a surface point
(triangle and barycentric weights), which frame a's mesh places at a pixel of I_a; where
a's z-buffer sees that point, the synthetic pixel takes I_a's colour there. That is the
paper's texture map without the UV atlas in between (no resampling blur, a third of the
time). A tracked vertex p, seen at
``x_a = pi(v_p(theta_a))`` in I_a, is then found in I_b at ``y = pi(v_p(theta_b)) + f``,
and the correspondence is kept as a *displacement* ``d_p = y - x_a``: the window solver asks
``pi(v_p(theta'_b)) - pi(v_p(theta'_a)) = d_p`` of its own parameters. Texture taken with a
mesh a little off the person therefore moves the solution by nothing: the displacement
is the image motion of that pixel, wherever the mesh sat.

Everything runs on the person's crop scaled to at most ``max_side`` pixels ("work"
pixels): rasterising, texturing and the flow cost a fixed amount per frame whatever the
video's resolution. Texels and vertices outside the person (``selfie_segmentation``) are
dropped, so background never enters the texture.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from monocap.body import BodyModel, BodyParams, skin_mesh
from monocap.refine.flow import FlowSettings, flow_targets, sample
from monocap.render import (
    Fragments,
    crop_window,
    project_points,
    rasterize,
    vertex_visibility,
)


@dataclass(frozen=True)
class PairSettings:
    """How the correspondences are made (fingerprinted through RefineSettings)."""

    max_side: int = 256  # work pixels on the crop's long side
    margin_px: int = 16  # crop margin around the projected mesh, source pixels
    min_person: float = 0.5  # person probability a texel / vertex needs (0: no mask)
    flow: FlowSettings = dataclasses.field(default_factory=FlowSettings)


@dataclass(frozen=True)
class FrameView:
    """One frame at its fitted pose, in work pixels.

    ``crop (h, w, 3) uint8`` the scaled crop; source pixel = (work + 0.5) / scale - 0.5 +
    origin, per axis (``scale (2,)``, ``origin (2,)``); ``camera`` the work intrinsics;
    ``vertices (V, 3)`` metres; ``fragments`` their raster in the crop; ``visible (N,)`` and
    ``points (N, 2)`` work px for the tracked vertices; ``person (h, w) float32`` or None.
    """

    crop: np.ndarray
    origin: np.ndarray
    scale: np.ndarray
    camera: tuple[float, float, float, float]
    vertices: np.ndarray
    fragments: Fragments
    visible: np.ndarray
    points: np.ndarray
    person: np.ndarray | None

    def to_source(self, work_xy: np.ndarray) -> np.ndarray:
        """Work pixels ``(N, 2)`` to source-image pixels."""
        return (np.asarray(work_xy, float) + 0.5) / self.scale - 0.5 + self.origin


@dataclass(frozen=True)
class PairFlow:
    """Correspondences from frame a to frame b.

    ``ids (n,) int64`` positions in the tracker's vertex list, ``disp (n, 2)`` source
    pixels (``y - x_a``, module docstring); ``cut`` True when the flow says the two frames
    do not show the same scene (a cut: the smoother then does not join them);
    ``plausible``, ``median_flow`` (source px) and ``photometric_ratio`` from the flow.
    """

    ids: np.ndarray
    disp: np.ndarray
    plausible: bool
    cut: bool
    median_flow: float
    photometric_ratio: float

    @staticmethod
    def empty(cut: bool = False) -> PairFlow:
        return PairFlow(np.zeros(0, np.int64), np.zeros((0, 2)), False, cut, 0.0, float("inf"))


def make_view(
    image: np.ndarray,
    model: BodyModel,
    params: BodyParams,
    camera: tuple[float, float, float, float],
    vertex_ids: np.ndarray,
    settings: PairSettings,
    segmenter=None,
    shaped: np.ndarray | None = None,
) -> FrameView:
    """:class:`FrameView` of ``image (H, W, 3) uint8`` at ``params`` seen by ``camera``;
    ``shaped``: the rest vertices of ``params.phi`` (:func:`monocap.body.rest_vertices`)."""
    verts = skin_mesh(model, params, shaped)
    h_img, w_img = image.shape[:2]
    win = crop_window(project_points(verts, camera), (w_img, h_img), settings.margin_px)
    s = min(1.0, settings.max_side / max(win.width, win.height))
    size = (max(round(win.width * s), 8), max(round(win.height * s), 8))
    crop = cv2.resize(image[win.slices], size, interpolation=cv2.INTER_AREA)
    scale = np.array([size[0] / win.width, size[1] / win.height])
    origin = np.array([win.x0, win.y0], float)
    fx, fy, cx, cy = camera
    cam = (
        fx * scale[0],
        fy * scale[1],
        (cx - origin[0] + 0.5) * scale[0] - 0.5,
        (cy - origin[1] + 0.5) * scale[1] - 0.5,
    )
    frags = rasterize(verts, model.faces, cam, (0, 0, size[0], size[1]), cull_backfaces=True)
    visible = vertex_visibility(verts, cam, frags)[vertex_ids]
    points = project_points(verts[vertex_ids], cam)
    person = segmenter.mask(crop) if segmenter is not None and settings.min_person > 0 else None
    return FrameView(crop, origin, scale, cam, verts, frags, visible, points, person)


def synthetic_image(a: FrameView, b: FrameView, faces: np.ndarray, min_person: float):
    """Frame b's mesh textured from frame a, over b's crop (module docstring).

    Returns ``(synth (h, w, 3) uint8, drawn (h, w) bool)`` in b's work pixels: ``drawn``
    where the pixel shows a surface point that frame a sees on the person.
    """
    fr = b.fragments
    pix = np.flatnonzero(fr.tri_id.ravel() >= 0)
    h, w = fr.tri_id.shape
    synth = b.crop.copy()
    drawn = np.zeros(h * w, bool)
    if not len(pix):
        return synth, drawn.reshape(h, w)
    tri = fr.tri_id.ravel()[pix]
    bary = fr.bary.reshape(-1, 3)[pix].astype(np.float64)
    corner = faces[tri]
    pts = np.einsum("nk,nkd->nd", bary, a.vertices[corner])
    uv = project_points(pts, a.camera)
    ha, wa = a.crop.shape[:2]
    ok = (uv[:, 0] >= 0) & (uv[:, 0] <= wa - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= ha - 1)
    ok &= pts[:, 2] > 0
    ix = np.clip(np.rint(uv[:, 0]).astype(np.int64), 0, wa - 1)
    iy = np.clip(np.rint(uv[:, 1]).astype(np.int64), 0, ha - 1)
    ok &= pts[:, 2] <= a.fragments.depth[iy, ix] + 0.01  # frame a sees it (z-buffer, 1 cm)
    if a.person is not None:
        ok &= a.person[iy, ix] >= min_person
    map_x = np.full(h * w, -1.0, np.float32)
    map_y = np.full(h * w, -1.0, np.float32)
    map_x[pix[ok]], map_y[pix[ok]] = uv[ok, 0], uv[ok, 1]
    warped = cv2.remap(
        a.crop, map_x.reshape(h, w), map_y.reshape(h, w), cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )  # fmt: skip
    drawn[pix[ok]] = True
    drawn = drawn.reshape(h, w)
    synth[drawn] = warped[drawn]
    return synth, drawn


def _person_at(view: FrameView, xy: np.ndarray) -> np.ndarray:
    if view.person is None:
        return np.ones(len(xy))
    return sample(view.person[:, :, None], xy)[:, 0]


def pair_flow(a: FrameView, b: FrameView, model: BodyModel, settings: PairSettings) -> PairFlow:
    """Correspondences of the tracked vertices from frame a to frame b (module docstring)."""
    synth, drawn_px = synthetic_image(a, b, np.asarray(model.faces), settings.min_person)
    if not drawn_px.any():
        return PairFlow.empty()
    both = np.flatnonzero(a.visible & b.visible)
    s = float(np.mean(b.scale))
    flow_settings = dataclasses.replace(
        settings.flow, max_side=10**9, fb_tolerance_px=settings.flow.fb_tolerance_px * s
    )
    h, w = b.crop.shape[:2]
    res = flow_targets(synth, b.crop, drawn_px, (0, 0, w, h), b.points[both], flow_settings)
    cut = bool(np.isfinite(res.photometric_ratio)) and (
        res.photometric_ratio > settings.flow.max_photometric_ratio
    )
    ok = res.valid.copy()
    # Only where the synthetic image really shows frame a's person texture, and where both
    # frames' pixels are the person's.
    drawn = sample(drawn_px[:, :, None].astype(np.float32), b.points[both])[:, 0] > 0.999
    ok &= drawn
    ok &= _person_at(a, a.points[both]) >= settings.min_person
    ok &= _person_at(b, res.targets) >= settings.min_person
    ids = both[ok]
    disp = b.to_source(res.targets[ok]) - a.to_source(a.points[ids])
    return PairFlow(
        ids.astype(np.int64),
        disp,
        bool(res.plausible),
        cut,
        float(res.median_flow / s),
        float(res.photometric_ratio),
    )
