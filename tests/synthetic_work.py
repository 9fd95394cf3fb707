"""A synthetic work directory for refine's tests and benchmark: rendered textured frames,
detections, and jittered fits of known smooth motion.

The body model moves smoothly (root yaw, arms, a slow drift); frames are its textured
render over a textured background; detections are the model's exact projections and
5-degree-tilted POFs; the "fit" is the truth plus per-frame jitter of the size the fit stage
shows on noisy detections (about 2 degrees per body joint, 1 cm of translation).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from monocap.body import BodyParams, load_body_model, skin_mesh
from monocap.camera import Intrinsics
from monocap.fit.model import KeypointModel
from monocap.fit.objective import build_problem
from monocap.fit.solver import summarise
from monocap.fit.stage import frame_record
from monocap.fit.synthetic import synthetic_measurements
from monocap.io.sources import open_source
from monocap.io.workdir import SCHEMA_VERSION, WorkDir
from monocap.render import Texture, crop_window, project_points, rasterize, render_textured

W, H = 360, 480


def truth(model, f: int, n: int) -> BodyParams:
    p = BodyParams.zeros(model)
    theta = p.theta.copy()
    arms = list(model.joint_groups["arms"])
    theta[0] = (0.0, 0.3 * np.sin(f / 6), 0.0)
    theta[arms[0]] = (0.0, 0.0, 0.4 + 0.3 * np.sin(f / 4))
    theta[arms[1]] = (0.0, 0.0, -0.4 - 0.2 * np.sin(f / 5))
    return BodyParams(theta, np.array([0.03 * f / n, 0.0, 3.2]), p.phi, p.sigma)


def detect_record(meas) -> dict[str, np.ndarray]:
    rec = {}
    for group in ("body", "L_hand", "R_hand", "face"):  # a record's prefix is the group's name
        prefix = group
        if group in meas.keypoints:
            rec[f"{prefix}_xy"] = meas.keypoints[group].uv.astype(np.float32)
            rec[f"{prefix}_conf"] = meas.keypoints[group].conf.astype(np.float32)
        if group in meas.pofs:
            rec[f"{prefix}_dir"] = meas.pofs[group].dirs.astype(np.float32)
            rec[f"{prefix}_dir_conf"] = meas.pofs[group].conf.astype(np.float32)
    rec["feet_xy"] = np.stack([meas.keypoints[g].uv for g in ("L_foot", "R_foot")]).astype(
        np.float32
    )
    rec["feet_conf"] = np.stack([meas.keypoints[g].conf for g in ("L_foot", "R_foot")]).astype(
        np.float32
    )
    return rec


def make_work(
    root: Path,
    n: int = 10,
    seed: int = 0,
    cut_at: int | None = None,
    size: tuple[int, int] = (W, H),
    focal: float = 620.0,
    ext: str = "png",
):
    """Write frames + meta + detect + fit into ``root``; return (work, truths, fits, km).

    ``size`` (W, H) pixels and ``focal`` pixels set the camera (the person is 3.2 m away);
    ``cut_at`` replaces that frame by a rotated copy, as a cut in the video would; ``ext``
    the frames' format ("png", or "jpg" at quality 95: a 1080p PNG of this noise texture
    takes longer to decode than a video frame).
    """
    w_img, h_img = size
    cam = (focal, focal, (w_img - 1) / 2, (h_img - 1) / 2)
    model = load_body_model()
    km = KeypointModel(model)
    rng = np.random.default_rng(seed)
    noise = rng.integers(0, 255, (40, 40, 3)).astype(np.uint8)
    tex = cv2.resize(noise, (512, 512), interpolation=cv2.INTER_CUBIC).astype(np.float32)
    texture = Texture(tex, np.ones((512, 512), bool))
    small = rng.integers(0, 255, (24, 18, 3)).astype(np.uint8)
    background = cv2.GaussianBlur(cv2.resize(small, (w_img, h_img)), (9, 9), 0)
    frames_dir = root / "frames"
    frames_dir.mkdir(parents=True)
    truths, fits = [], []
    body = list(model.joint_groups["body"])
    for f in range(n):
        p = truth(model, f, n)
        truths.append(p)
        v = skin_mesh(model, p)
        win = crop_window(project_points(v, cam), (w_img, h_img), 4)
        frags = rasterize(v, model.faces, cam, win, cull_backfaces=True)
        r = render_textured(
            v, model.faces, model.uv, model.uv_faces, texture, cam, win, fragments=frags
        )
        img = background.copy()
        crop = img[win.slices]
        crop[r.mask] = np.clip(r.rgb[r.mask], 0, 255).astype(np.uint8)
        if cut_at is not None and f == cut_at:
            img = np.ascontiguousarray(np.flipud(np.fliplr(img)))  # a cut: another view
        params = [cv2.IMWRITE_JPEG_QUALITY, 95] if ext == "jpg" else []
        cv2.imwrite(str(frames_dir / f"{f:04d}.{ext}"), img, params)
        theta = p.theta.copy()
        theta[body] += rng.normal(0, 0.035, (len(body), 3))
        fits.append(BodyParams(theta, p.t + rng.normal(0, 0.01, 3), p.phi, p.sigma))
    work = WorkDir(root / "work")
    src = open_source(frames_dir, fps=25.0)
    work.init(src.info, Intrinsics(*cam, origin="synthetic"), {"start": 0, "end": None, "step": 1})
    for f in range(n):
        meas = synthetic_measurements(
            km, truths[f], cam, np.random.default_rng(100 + f), noise_deg=5.0
        )
        det = detect_record(meas)
        problem = build_problem(meas, cam, model.prior, (w_img, h_img))
        fit = frame_record(km, summarise(problem, km, fits[f], ()), problem, warm=False)
        head = {"schema_version": SCHEMA_VERSION, "frame_index": f}
        work.write_frame(
            "detect", f, {**det, **head, "stage": "detect", "fingerprint": f"det{seed}-{f}"}
        )
        # Made from the detections' own POFs and the anatomical prior (what refine rebuilds).
        fit.update(pof_source=np.asarray("mediapipe"), pose_prior=np.asarray("anatomical"))
        work.write_frame("fit", f, {**fit, **head, "stage": "fit", "fingerprint": f"fit{seed}-{f}"})
    return work, truths, fits, km
