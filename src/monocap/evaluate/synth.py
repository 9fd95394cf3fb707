"""Synthetic sequences with exact ground truth: the body model rendered by our rasteriser.

A sequence is one person (random plausible shape phi, a painted texture), one motion
(:mod:`monocap.evaluate.motion` or a BVH file), a fixed pinhole camera at the origin
(OpenCV axes) and one directional light. The person stands ``view`` degrees turned from
the camera (0 faces it, 180 shows the back) and is framed whole (``full``) or from the hips
up (``upper``). Everything random comes from one ``numpy`` generator seeded by ``seed``, so
a seed and the settings fix every pixel and every number of ``gt.npz``
(docs/eval.md lists its fields).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monocap.body import (
    BodyModel,
    BodyParams,
    lbs,
    posed_joints,
    rest_joints,
    rest_vertices,
    skin_mesh,
)
from monocap.body.keypoints import point_set, points_forward
from monocap.body.model import KEYPOINT_GROUPS
from monocap.camera import default_intrinsics
from monocap.errors import UsageError
from monocap.evaluate.appearance import (
    Appearance,
    image_background,
    paint_texture,
    procedural_background,
)
from monocap.evaluate.motion import Motion, procedural_motion
from monocap.render import (
    Rendered,
    composite,
    crop_window,
    project_points,
    rasterize,
    render_textured,
    shade_lambert,
    vertex_normals,
)

log = logging.getLogger(__name__)

GT_KIND = "monocap-synth-gt"
GT_VERSION = 1
VIEWS: dict[str, float] = {"front": 0.0, "three-quarter": 40.0, "side": 90.0, "back": 180.0}
FRAMINGS: tuple[str, ...] = ("full", "upper")
# What a motion's horizontal root travel does (docs/eval.md): ``keep`` it (the person may
# leave the image; those frames say so in ``in_image``), ``remove`` it (walking on the spot,
# the vertical bob kept), or ``pan`` the camera about its vertical axis to follow the root.
TRAVELS: tuple[str, ...] = ("keep", "remove", "pan")


@dataclass(frozen=True)
class SynthSettings:
    """What to render. ``view``: a name of :data:`VIEWS` or degrees as text; ``phi_scale``:
    the standard deviation of shape coefficients 1-9 (see :func:`random_shape`)."""

    frames: int = 24
    width: int = 640
    height: int = 360
    fps: float = 30.0
    seed: int = 0
    motion: str = "gesture"
    view: str = "front"
    framing: str = "full"
    phi_scale: float = 0.5
    backgrounds: Path | None = None
    noise: float = 2.0  # sensor noise, standard deviation in grey levels
    travel: str = "keep"  # one of TRAVELS

    def view_degrees(self) -> float:
        if self.view in VIEWS:
            return VIEWS[self.view]
        try:
            return float(self.view)
        except ValueError as err:
            raise UsageError(
                f"--view must be one of {', '.join(VIEWS)} or degrees, not {self.view!r}"
            ) from err

    def check(self) -> None:
        if self.frames < 1:
            raise UsageError(f"--frames must be at least 1, not {self.frames}")
        if self.width < 64 or self.height < 64:
            raise UsageError(f"--size must be at least 64x64, not {self.width}x{self.height}")
        if self.framing not in FRAMINGS:
            raise UsageError(f"--framing must be one of {', '.join(FRAMINGS)}")
        if not self.fps > 0:
            raise UsageError(f"--fps must be positive, not {self.fps}")
        if not 0 <= self.noise <= 50:
            raise UsageError(f"--noise must be between 0 and 50 grey levels, not {self.noise}")
        if self.travel not in TRAVELS:
            raise UsageError(f"--travel must be one of {', '.join(TRAVELS)}, not {self.travel!r}")
        self.view_degrees()


@dataclass(frozen=True)
class Scene:
    """The per-sequence constants: camera ``(fx, fy, cx, cy)`` pixels, shape ``phi (S,)``,
    the base yaw (radians), root position ``anchor (3,)`` metres, light and appearance."""

    camera: tuple[float, float, float, float]
    phi: np.ndarray
    yaw: float
    anchor: np.ndarray
    light_dir: np.ndarray
    ambient: float
    appearance: Appearance
    background: np.ndarray
    background_kind: str


@dataclass(frozen=True)
class SynthSequence:
    """Rendered frames ``(H, W, 3) uint8`` RGB and the arrays of ``gt.npz``."""

    frames: list[np.ndarray]
    gt: dict[str, np.ndarray]


def yaw_rotation(yaw: float) -> np.ndarray:
    """Axis-angle ``(3,)`` of a turn by ``yaw`` radians about the model's vertical (y) axis.

    Positive yaw turns the subject to its left as seen from above (y points down).
    """
    return np.array([0.0, -yaw, 0.0])


def place_person(
    model: BodyModel,
    phi: np.ndarray,
    camera: tuple[float, float, float, float],
    size: tuple[int, int],
    framing: str,
    rng: np.random.Generator,
) -> np.ndarray:
    """Where the root's head goes ``(3,)``, camera metres, to frame the rest body."""
    fx, fy, cx, cy = camera
    w, h = size
    verts = rest_vertices(model, phi)
    root = rest_joints(model, phi)[0]
    top, bottom = verts[:, 1].min(), verts[:, 1].max()
    if framing == "upper":
        # From a little above the head to just below the hips: legs leave the frame.
        top, bottom = top - 0.05, root[1] + 0.1
        fill = rng.uniform(0.95, 1.05)
    else:
        fill = rng.uniform(0.72, 0.85)
    height = bottom - top
    z = fy * height / (fill * h)
    centre_y = 0.5 * (top + bottom) - root[1]  # body centre relative to the root, model y
    y = -centre_y + (cy - h / 2) * z / fy
    x = rng.uniform(-0.08, 0.08) * w * z / fx
    return np.array([x, y + rng.uniform(-0.02, 0.02) * h * z / fy, z])


# Component 0 of the default model is stature, 0.32 m per unit (Anny spans children to tall
# adults): drawn apart so heights stay adult, about 1.55-2.03 m around 1.74 m.
STATURE_MEAN, STATURE_SD, STATURE_RANGE = 0.3, 0.3, (-0.3, 0.9)


def random_shape(n_shape: int, scale: float, rng: np.random.Generator) -> np.ndarray:
    """A plausible adult shape ``phi (S,)``: stature as above, components 1-9 from
    N(0, scale^2) clipped to +-1.5, the rest (almost no variance) zero."""
    phi = np.zeros(n_shape)
    n_random = min(10, n_shape)
    phi[:n_random] = np.clip(rng.normal(0.0, scale, n_random), -1.5, 1.5)
    if n_shape:
        phi[0] = np.clip(rng.normal(STATURE_MEAN, STATURE_SD), *STATURE_RANGE)
    return phi


def make_scene(model: BodyModel, settings: SynthSettings, rng: np.random.Generator) -> Scene:
    """Draw the sequence's constants (shape, camera, light, texture, background)."""
    size = (settings.width, settings.height)
    cam = default_intrinsics(*size)
    f = cam.fx * rng.uniform(0.9, 1.15)
    camera = (f, f, cam.cx, cam.cy)
    phi = random_shape(model.n_shape, settings.phi_scale, rng)
    yaw = np.radians(settings.view_degrees() + rng.uniform(-8.0, 8.0))
    anchor = place_person(model, phi, camera, size, settings.framing, rng)
    # The light travels away from the camera side and downwards, a little sideways.
    light = np.array([rng.uniform(-0.6, 0.6), rng.uniform(0.2, 0.8), 1.0])
    light /= np.linalg.norm(light)
    ambient = float(rng.uniform(0.35, 0.55))
    appearance = paint_texture(model, rng)
    if settings.backgrounds is not None:
        background = image_background(settings.backgrounds, size, rng)
        kind = f"images:{Path(settings.backgrounds).name}"
    else:
        background = procedural_background(size, rng)
        kind = "procedural"
    return Scene(camera, phi, float(yaw), anchor, light, ambient, appearance, background, kind)


def without_travel(motion: Motion) -> Motion:
    """``motion`` with the root's horizontal offset (model x and z) held at frame 0's."""
    off = np.array(motion.root_offset, dtype=np.float64, copy=True)
    off[:, [0, 2]] = off[:1, [0, 2]]
    return Motion(motion.name, motion.theta, motion.root_yaw, off, motion.sigma)


def root_position(scene: Scene, motion: Motion, f: int) -> np.ndarray:
    """The root joint of frame ``f`` before any pan, camera coordinates ``(3,)`` metres."""
    turn = lbs.rodrigues(yaw_rotation(scene.yaw + float(motion.root_yaw[f]))[None])[0]
    return scene.anchor + turn @ motion.root_offset[f]


def pan_angles(scene: Scene, motion: Motion, n_frames: int) -> np.ndarray:
    """Camera yaw ``(F,)`` radians that keeps the root at the bearing the scene placed the
    person at (``travel=pan``; a motion's root path need not start there): the camera turns
    about its own vertical (y) axis as the root moves sideways."""
    roots = np.array([root_position(scene, motion, f) for f in range(n_frames)])
    bearing = np.unwrap(np.arctan2(roots[:, 0], roots[:, 2]))
    return bearing - np.arctan2(scene.anchor[0], scene.anchor[2])


def frame_params(
    model: BodyModel, scene: Scene, motion: Motion, f: int, pan: float = 0.0
) -> BodyParams:
    """The body parameters of frame ``f``: the motion, turned by the view and placed, seen
    by the camera turned ``pan`` radians about its vertical axis (positive: towards +x)."""
    theta = np.array(motion.theta[f], dtype=np.float64, copy=True)
    turn = lbs.rodrigues(yaw_rotation(scene.yaw + float(motion.root_yaw[f]))[None])[0]
    own = lbs.rodrigues(theta[:1])[0]
    head = rest_joints(model, scene.phi)[0]
    root = scene.anchor + turn @ motion.root_offset[f]
    # The camera turning by +pan about y moves the world by -pan in camera coordinates.
    c, s = np.cos(pan), np.sin(pan)
    view = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    theta[0] = _log_rotation(view @ turn @ own)
    t = view @ root - head
    return BodyParams(theta=theta, t=t, phi=scene.phi.copy(), sigma=motion.sigma[f].copy())


def _log_rotation(rot: np.ndarray) -> np.ndarray:
    """Axis-angle ``(3,)`` of a rotation matrix ``(3, 3)`` (OpenCV's Rodrigues)."""
    vec, _ = cv2.Rodrigues(np.asarray(rot, dtype=np.float64))
    return vec.reshape(3)


def render_frame(
    model: BodyModel, scene: Scene, params: BodyParams, rng: np.random.Generator, noise: float = 2.0
) -> np.ndarray:
    """One ``(H, W, 3) uint8`` RGB frame of the person over the scene's background."""
    h, w = scene.background.shape[:2]
    verts = skin_mesh(model, params)
    window = crop_window(project_points(verts, scene.camera), (w, h), margin=2)
    frags = rasterize(verts, model.faces, scene.camera, window, cull_backfaces=True)
    if not frags.mask.any():  # the person is wholly outside the image (or behind the camera)
        return _finish(scene.background.astype(np.float32), rng, noise)
    tex = render_textured(
        verts,
        model.faces,
        model.uv,
        model.uv_faces,
        scene.appearance.texture,
        scene.camera,
        window,
        fragments=frags,
    )
    light = shade_lambert(
        frags,
        model.faces,
        vertex_normals(verts, model.faces),
        (1.0, 1.0, 1.0),
        light_dir=scene.light_dir,
        ambient=scene.ambient,
    )
    shaded = Rendered(tex.rgb * light.rgb, frags.mask, window)
    return _finish(composite(scene.background, shaded, scale=255.0).astype(np.float32), rng, noise)


def _finish(img: np.ndarray, rng: np.random.Generator, noise: float) -> np.ndarray:
    """A camera is never pixel-sharp, and its sensor is noisy: soften edges, add grain.
    ``(H, W, 3) float32`` 0..255 -> ``uint8``."""
    img = cv2.GaussianBlur(img, (0, 0), 0.7)
    if noise > 0:
        img += rng.normal(0.0, noise, size=img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


# A keypoint counts as visible when it lies at most this far behind the nearest surface at
# its pixel: joint centres sit 2-10 cm inside their limb, while a hand behind the torso or a
# face seen from behind is 15 cm or more behind the surface that hides it.
OCCLUSION_TOLERANCE_M = 0.12


def unoccluded(
    model: BodyModel,
    vertices: np.ndarray,
    points: np.ndarray,
    camera: tuple[float, float, float, float],
    size: tuple[int, int],
) -> np.ndarray:
    """``(K,) bool``: points ``(K, 3)`` not hidden by the body (z-buffer test, heuristic
    tolerance :data:`OCCLUSION_TOLERANCE_M`); points outside the image count as unoccluded."""
    uv = project_points(points, camera)
    window = crop_window(project_points(vertices, camera), size, margin=2)
    frags = rasterize(vertices, model.faces, camera, window, cull_backfaces=True)
    col = np.rint(uv[:, 0]).astype(np.int64) - window.x0
    row = np.rint(uv[:, 1]).astype(np.int64) - window.y0
    inside = (col >= 0) & (col < window.width) & (row >= 0) & (row < window.height)
    depth = np.full(len(points), np.inf)
    depth[inside] = frags.depth[row[inside], col[inside]]
    return points[:, 2] <= depth + OCCLUSION_TOLERANCE_M


def keypoint_layout(model: BodyModel) -> tuple[tuple[str, ...], np.ndarray, tuple[str, ...]]:
    """Groups, ``(G + 1,)`` starts and qualified ``group/name`` names of the stacked keypoints
    (the same order as ``WORK/fit``'s ``keypoints``)."""
    groups = tuple(g for g in KEYPOINT_GROUPS if g in model.keypoints)
    sizes = [len(model.keypoints[g].names) for g in groups]
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    names = tuple(f"{g}/{n}" for g in groups for n in model.keypoints[g].names)
    return groups, starts, names


@dataclass(frozen=True)
class Prepared:
    """A sequence before rendering: its scene, its motion and the settings."""

    settings: SynthSettings
    scene: Scene
    motion: Motion
    pan: np.ndarray  # (F,) camera yaw, radians (zero unless travel is pan)

    def params(self, model: BodyModel, f: int) -> BodyParams:
        return frame_params(model, self.scene, self.motion, f, float(self.pan[f]))


def prepare(
    model: BodyModel,
    settings: SynthSettings,
    motion: Motion | Callable[[np.ndarray], Motion] | None = None,
) -> Prepared:
    """Draw the scene and (unless given, e.g. from BVH) the procedural motion; ``motion`` may
    also be a function of the drawn shape ``phi (S,)`` returning the motion.

    The scene, the motion and the sensor noise use separate streams seeded by
    ``(seed, stream)``, so a longer sequence of the same seed shows the same person.
    """
    settings.check()
    scene = make_scene(model, settings, np.random.default_rng([settings.seed, 0]))
    if callable(motion):  # made for the drawn shape (a retargeted clip: monocap.mocap.motion)
        motion = motion(scene.phi)
    if motion is None:
        motion = procedural_motion(
            model,
            settings.motion,
            settings.frames,
            np.random.default_rng([settings.seed, 1]),
            settings.fps,
        )
    elif motion.n_frames < settings.frames:
        raise UsageError(
            f"the motion has {motion.n_frames} frames, fewer than --frames {settings.frames}"
        )
    if settings.travel == "remove":
        motion = without_travel(motion)
    pan = (
        pan_angles(scene, motion, settings.frames)
        if settings.travel == "pan"
        else np.zeros(settings.frames)
    )
    return Prepared(settings, scene, motion, pan)


def ground_truth(
    model: BodyModel, prep: Prepared, model_name: str = "default"
) -> dict[str, np.ndarray]:
    """The arrays of ``gt.npz`` (docs/eval.md): parameters, 3D joints and keypoints in camera
    coordinates, their projections, and the camera, light and scene choices."""
    s, scene = prep.settings, prep.scene
    groups, starts, names = keypoint_layout(model)
    pts = point_set(model, groups)
    n = s.frames
    theta, t, sigma, joints, kps, seen = [], [], [], [], [], []
    for f in range(n):
        p = prep.params(model, f)
        theta.append(p.theta)
        t.append(p.t)
        sigma.append(p.sigma)
        joints.append(posed_joints(model, p))
        kps.append(points_forward(model, p, pts))
        seen.append(
            unoccluded(model, skin_mesh(model, p), kps[-1], scene.camera, (s.width, s.height))
        )
    kp3 = np.asarray(kps)
    uv = project_points(kp3.reshape(-1, 3), scene.camera).reshape(n, -1, 2)
    inside = (
        (uv[..., 0] >= 0)
        & (uv[..., 0] <= s.width - 1)
        & (uv[..., 1] >= 0)
        & (uv[..., 1] <= s.height - 1)
        & (kp3[..., 2] > 0)
    )
    return {
        "kind": np.asarray(GT_KIND),
        "schema_version": np.int64(GT_VERSION),
        "frames": np.arange(n, dtype=np.int64),
        "fps": np.float64(s.fps),
        "image_size": np.asarray([s.width, s.height], np.int64),
        "camera": np.asarray(scene.camera, np.float64),
        "model": np.asarray(model_name),
        "joint_names": np.asarray(model.joint_names),
        "expr_names": np.asarray(model.expr_names, dtype=np.str_),
        "theta": np.asarray(theta, np.float32),
        "t": np.asarray(t, np.float32),
        "phi": np.asarray(scene.phi, np.float32),
        "sigma": np.asarray(sigma, np.float32),
        "joints": np.asarray(joints, np.float32),
        "keypoints": kp3.astype(np.float32),
        "keypoints_2d": uv.astype(np.float32),
        "in_image": inside,
        "visible": inside & np.asarray(seen),
        "keypoint_groups": np.asarray(groups),
        "keypoint_starts": starts,
        "keypoint_names": np.asarray(names),
        "light_dir": scene.light_dir.astype(np.float64),
        "ambient": np.float64(scene.ambient),
        "colours": scene.appearance.colours.astype(np.float32),
        "seed": np.int64(s.seed),
        "motion": np.asarray(prep.motion.name),
        "view": np.asarray(s.view),
        "view_yaw": np.float64(scene.yaw),
        "framing": np.asarray(s.framing),
        "noise": np.float64(s.noise),
        "travel": np.asarray(s.travel),
        "camera_pan": np.asarray(prep.pan, np.float64),
        "background": np.asarray(scene.background_kind),
    }


def render_frames(model: BodyModel, prep: Prepared) -> Iterator[np.ndarray]:
    """The ``(H, W, 3) uint8`` RGB frames, one by one."""
    rng = np.random.default_rng([prep.settings.seed, 2])
    for f in range(prep.settings.frames):
        params = prep.params(model, f)
        yield render_frame(model, prep.scene, params, rng, prep.settings.noise)


def synthesize(
    model: BodyModel,
    settings: SynthSettings,
    motion: Motion | None = None,
    model_name: str = "default",
) -> SynthSequence:
    """Render a whole sequence in memory: frames and ground truth."""
    prep = prepare(model, settings, motion)
    return SynthSequence(list(render_frames(model, prep)), ground_truth(model, prep, model_name))
