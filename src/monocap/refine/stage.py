"""The refine stage: frames + ``WORK/fit`` + ``WORK/detect`` in, ``WORK/refine`` out.

Implements :class:`monocap.stage.Stage`. The selected frames are cut into chunks of
``chunk`` frames; each chunk is solved as one window together with ``overlap`` frames of
context on each side (:mod:`monocap.refine.window`), from the fit and the texture
correspondences of consecutive frames (:mod:`monocap.refine.pairs`, computed at the fitted
poses, so no frame depends on another's *refined* result). A chunk's frames therefore
depend only on the inputs of its window: any shard, resumed run or separate job writes the
bytes of one uninterrupted run, and only one window's images and views are held at a time.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from monocap.body import BodyParams, rest_vertices
from monocap.body.keypoints import JacobianPlan, vertex_point_set
from monocap.errors import FrameError
from monocap.fit.frame import FitSettings
from monocap.fit.measurements import DETECT_FIELDS, from_detect
from monocap.fit.model import KeypointModel
from monocap.fit.objective import FrameProblem, build_problem
from monocap.fit.pose_prior import with_pose_prior
from monocap.fit.solver import summarise
from monocap.fit.stage import frame_record, keypoint_kind, lifted_measurements, window_lifter
from monocap.io.sources import Frame
from monocap.refine.pairs import FrameView, PairFlow, make_view, pair_flow
from monocap.refine.settings import RefineSettings
from monocap.refine.smooth import smooth_channels
from monocap.refine.window import (
    VertexLinearisation,
    WindowProblem,
    WindowResult,
    WindowSolver,
    linearise_vertices,
)
from monocap.stage import Shard, StageContext
from monocap.track.records import fit_person
from monocap.track.visibility import multi_fields, visible_person

log = logging.getLogger(__name__)

PARAM_FIELDS = ("theta", "t", "phi", "sigma")
# Reading all of fit's fields took 2x as long; pof_source / pose_prior: how the fit built
# its frame problem (absent in older results: the settings' values, the fit's defaults).
FIT_FIELDS = (*PARAM_FIELDS, "upper_body_only", "pof_source", "pose_prior", "keypoint_defs")


def params_of(rec: dict[str, np.ndarray], prefix: str = "") -> BodyParams:
    """Parameters stored in a fit/refine record (float64), optionally prefixed fields."""
    return BodyParams(*(np.asarray(rec[prefix + f], np.float64) for f in PARAM_FIELDS))


_SPREAD: dict[tuple[str, int], np.ndarray] = {}  # spread_vertices' answers (few: per model)


def spread_vertices(vertices: np.ndarray, n: int) -> np.ndarray:
    """``(n,) int64`` indices of ``vertices (V, 3)`` spread over the surface.

    Farthest-point sampling from the vertex nearest the centroid: deterministic, and each
    new vertex is the one farthest from all chosen so far. Remembered per process (keyed by
    the vertices' bytes): each refine chunk of ``run --jobs`` builds a stage, and the
    sampling was a tenth of a chunk's time.
    """
    v = np.asarray(vertices, float)
    key = (hashlib.sha256(v.tobytes()).hexdigest(), int(n))
    if key not in _SPREAD:
        if len(_SPREAD) >= 8:
            _SPREAD.clear()
        _SPREAD[key] = _farthest_points(v, n)
    return _SPREAD[key].copy()


def _farthest_points(v: np.ndarray, n: int) -> np.ndarray:
    # Squared distances per coordinate, updated in place: the same order as distances,
    # and 800 vertices of 13,718 took 0.8 s of CPU with a norm per step (8 ms per frame of
    # a 100-frame clip, each process).
    n = min(int(n), len(v))
    chosen = np.empty(n, np.int64)
    x, y, z = (np.ascontiguousarray(v[:, i]) for i in range(3))
    c = v.mean(axis=0)
    chosen[0] = int(np.argmin((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2))
    dist = np.full(len(v), np.inf)
    step, tmp = np.empty(len(v)), np.empty(len(v))
    for k in range(1, n):
        j = chosen[k - 1]
        np.subtract(x, x[j], out=step)
        np.multiply(step, step, out=step)
        np.subtract(y, y[j], out=tmp)
        step += tmp * tmp
        np.subtract(z, z[j], out=tmp)
        step += tmp * tmp
        np.minimum(dist, step, out=dist)
        chosen[k] = int(np.argmax(dist))
    return np.sort(chosen)


def switched(a: _Frame, b: _Frame, max_jump: float) -> bool:
    """Whether the fitted person of frame b is another one than frame a's: the projected
    root moves more than ``max_jump`` times the larger body box (px) in one frame.

    The detector follows one person but may switch to another in the same shot (the
    Sports2D demo, frame 169: 707 px); no flow test sees it, and smoothing across the
    switch pulled both people's frames off their detections.
    """
    uv = []
    for f in (a, b):
        fx, fy, cx, cy = f.problem.intrinsics
        t = np.asarray(f.fit.t, float)
        if not t[2] > 0:
            return True
        uv.append(np.array([fx * t[0] / t[2] + cx, fy * t[1] / t[2] + cy]))
    box = max(a.problem.box_px, b.problem.box_px, 1.0)
    return bool(np.linalg.norm(uv[1] - uv[0]) > max_jump * box)


@dataclass(frozen=True)
class Chunking:
    """Frames per chunk (``size``) and context frames on each side (``overlap``)."""

    size: int = 32
    overlap: int = 8

    def chunk_of(self, position: int) -> int:
        return position // self.size

    def window(self, chunk: int, n_frames: int) -> tuple[int, int]:
        """Selected positions [lo, hi) solved for ``chunk``: its frames and their context."""
        lo = max(0, chunk * self.size - self.overlap)
        hi = min(n_frames, (chunk + 1) * self.size + self.overlap)
        return lo, hi

    def shard_blocks(self, indices: list[int], shard: Shard) -> list[int]:
        """This shard's part of ``indices``, cut at chunk boundaries."""
        chunks = [indices[i : i + self.size] for i in range(0, len(indices), self.size)]
        return [i for c in shard.take(chunks) for i in c]


@dataclass
class _Frame:
    """One window frame's inputs: fit parameters and problem, detection confidences, and
    the POF source and pose prior the problem was built with (the fit's)."""

    fit: BodyParams
    problem: FrameProblem
    conf: dict[str, float]
    pof_source: str
    pose_prior: str


class RefineStage:
    """Sequence-level refinement after the fit (module docstring)."""

    name = "refine"
    version = 3  # 3: the window stops at a 1 % gain (ftol 1e-2)
    needs_frames = False  # the stage reads its windows' frames itself

    def __init__(
        self,
        kmodel: KeypointModel,
        model_name: str,
        settings: RefineSettings | None = None,
        selected: list[int] | None = None,
        models_dir: Path | str | None = None,
        person: int | None = None,
    ) -> None:
        self.kmodel = kmodel
        # Records of several people: the track id this stage refines (None: the flat person;
        # monocap.pipeline.people runs one stage per person).
        self.person = person
        self.model_name = model_name
        self.refine_settings = settings or RefineSettings()
        s = self.refine_settings
        self.chunking = Chunking(s.chunk, s.overlap)
        self.selected = list(selected or [])
        self.position = {i: p for p, i in enumerate(self.selected)}
        self.models_dir = models_dir
        self._built = False
        self._views: dict[int, FrameView | None] = {}
        self._frames: dict[int, _Frame | None] = {}
        self._lins: dict[int, VertexLinearisation] = {}
        self._pairs: dict[int, PairFlow | None] = {}
        self._chunk: tuple[int, dict[int, dict[str, Any]]] | None = None
        self._fingerprints: dict[int, str] = {}
        self._rest: tuple[bytes, np.ndarray] | None = None

    # -- per-model tables, built on first use (a fully resumed run needs none) --------------

    def _build(self) -> None:
        if self._built:
            return
        s = self.refine_settings
        m = self.kmodel.model
        zero = BodyParams.zeros(m)
        self.vertex_ids = spread_vertices(rest_vertices(m, zero.phi), s.n_vertices)
        self.layout = self.kmodel.layout(("body",), translation=True)
        self.plan = JacobianPlan.build(m, vertex_point_set(m, self.vertex_ids), self.layout)
        self.solver = WindowSolver(self.kmodel, self.layout, s.weights)
        self._lifters: dict[str, Any] = {}
        self.segmenter = None
        if s.segmentation:
            from monocap.refine.segment import PersonSegmenter

            self.segmenter = PersonSegmenter(self.models_dir)
        self._built = True

    def settings(self) -> dict[str, Any]:
        out = {"model": self.model_name, "refine": self.refine_settings.to_dict()}
        if self.kmodel.detector_digest is not None:
            out["detector_keypoints_digest"] = self.kmodel.detector_digest
        return out

    # -- fingerprints: a frame's result depends on its whole window --------------------------

    def input_fingerprint(self, ctx: StageContext, index: int) -> str:
        pos = self.position.get(index, -1)
        if pos < 0:
            return "unselected"
        chunk = self.chunking.chunk_of(pos)
        if chunk not in self._fingerprints:
            lo, hi = self.chunking.window(chunk, len(self.selected))
            h = hashlib.sha256()
            for i in self.selected[lo:hi]:
                fit = ctx.load("fit", i, ("fingerprint",))
                det = ctx.load("detect", i, ("fingerprint",))
                fp = [("missing" if r is None else str(r["fingerprint"])) for r in (fit, det)]
                src = ctx.source.frame_fingerprint(i) if ctx.source is not None else "-"
                h.update(f"{i}|{fp[0]}|{fp[1]}|{src};".encode())
            self._fingerprints = {chunk: h.hexdigest()[:32]}
        return f"window={self._fingerprints[chunk]}|position={pos}"

    # -- inputs ------------------------------------------------------------------------------

    def _load(self, ctx: StageContext, index: int) -> _Frame | None:
        if index not in self._frames:
            self._frames[index] = self._read(ctx, index)
        return self._frames[index]

    def _lin(self, index: int, frame: _Frame) -> VertexLinearisation:
        if index not in self._lins:
            self._lins[index] = linearise_vertices(
                self.kmodel, self.layout, self.plan, frame.fit, frame.problem.intrinsics
            )
        return self._lins[index]

    def _read(self, ctx: StageContext, index: int) -> _Frame | None:
        if self.person is None:
            fit = ctx.load("fit", index, FIT_FIELDS)
            det = ctx.load("detect", index, DETECT_FIELDS)
        else:  # that person's fit, and detections with what others hide missing
            fit = ctx.load("fit", index)
            fit = None if fit is None else fit_person(fit, self.person)
            det = visible_person(
                ctx.load("detect", index, multi_fields(DETECT_FIELDS)), self.person
            )
        if fit is None or det is None:
            return None
        # The window compares the detections with the points fit compared them with.
        kind, own = str(fit.get("keypoint_defs", "model")), keypoint_kind(self.kmodel)
        if kind != own:
            raise FrameError(
                f"fit compared the 2D keypoints as {kind!r}, this refine as {own!r}: "
                "run fit again with one --keypoints"
            )
        cam = ctx.meta.camera
        upper = "on" if bool(fit.get("upper_body_only", False)) else "off"
        self._build()
        meas = from_detect(det)
        # The fit's POFs (the lifter's by default) and pose prior: with MediaPipe's POFs
        # and the anatomical prior, the window pulled every pose away from the fit's
        # (validation: MPJPE 115 -> 120 mm, root 514 -> 704 mm on three sequences).
        s = self.refine_settings
        pof = str(fit["pof_source"]) if "pof_source" in fit else s.pof_source
        prior = str(fit["pose_prior"]) if "pose_prior" in fit else s.pose_prior
        fit_settings = FitSettings(pof_source=pof, pose_prior=prior)
        if pof not in self._lifters:
            self._lifters[pof] = window_lifter(fit_settings)
        meas = lifted_measurements(self._lifters[pof], fit_settings, ctx, index, meas, self.person)
        problem = build_problem(
            meas,
            (cam.fx, cam.fy, cam.cx, cam.cy),
            self.kmodel.model.prior,
            ctx.meta.image_size,
            upper_body=upper,
        )
        problem = with_pose_prior(problem, self.kmodel.model, prior)
        conf = {}
        for group in ("L_hand", "R_hand", "face"):
            kp = meas.keypoints.get(group)
            c = 0.0 if kp is None else float(np.mean(np.nan_to_num(kp.conf)))
            conf[group] = min(max(c, 0.0), 1.0)
        return _Frame(params_of(fit), problem, conf, pof, prior)

    def _shaped(self, phi: np.ndarray) -> np.ndarray:
        """The rest vertices of shape ``phi`` (one per sequence; 2 ms a frame to blend)."""
        key = np.asarray(phi, np.float64).tobytes()
        if self._rest is None or self._rest[0] != key:
            self._rest = (key, rest_vertices(self.kmodel.model, phi))
        return self._rest[1]

    def _make_views(self, ctx: StageContext, indices: list[int], frames: list) -> None:
        """Views of the window's frames, reading each frame once and keeping only its view
        (a crop of at most 256 px): memory does not grow with the video's resolution."""
        todo = {i: f for i, f in zip(indices, frames, strict=True) if i not in self._views}
        if not todo:
            return
        if ctx.source is None:
            raise FrameError("refine needs the source frames")
        for item in ctx.source.iter_frames(sorted(todo)):
            if isinstance(item, Frame) and todo.get(item.index) is not None:
                frame = todo[item.index]
                self._views[item.index] = make_view(
                    item.image,
                    self.kmodel.model,
                    frame.fit,
                    frame.problem.intrinsics,
                    self.vertex_ids,
                    self.refine_settings.pairs,
                    self.segmenter,
                    self._shaped(frame.fit.phi),
                )
        for i in todo:
            self._views.setdefault(i, None)  # unreadable frame or no fit: no view

    def _pair(self, a: int, fa: _Frame, b: int, fb: _Frame) -> PairFlow | None:
        if a not in self._pairs:
            s = self.refine_settings
            va, vb = self._views.get(a), self._views.get(b)
            pair = None
            if va is not None and vb is not None:
                pair = pair_flow(va, vb, self.kmodel.model, s.pairs)
                if len(pair.ids) < s.min_tracked or not pair.plausible:
                    pair = PairFlow(
                        pair.ids[:0],
                        pair.disp[:0],
                        pair.plausible,
                        pair.cut,
                        pair.median_flow,
                        pair.photometric_ratio,
                    )
            self._pairs[a] = pair
        return self._pairs[a]

    def prepare(self, ctx: StageContext, indices: list[int]) -> None:
        """Compute ahead what the chunks will need of these selected frames, whose fit is
        final: their inputs, views, the flow to the next selected frame (once both ends are
        prepared) and vertex linearisations. ``monocap run --jobs`` calls it as fit settles
        frames, so a chunk finds them done; each is the value the chunk would compute (it
        depends only on its frames' records and images), so the files do not change."""
        todo = sorted(i for i in set(indices) if i in self.position)
        if not todo:
            return
        self._make_views(ctx, todo, [self._load(ctx, i) for i in todo])
        sel = self.selected

        def after(i: int) -> int | None:
            p = self.position[i] + 1
            return sel[p] if p < len(sel) else None

        def before(i: int) -> int | None:
            p = self.position[i] - 1
            return sel[p] if p >= 0 else None

        near = sorted({j for i in todo for j in (before(i), i, after(i)) if j is not None})
        for a in near:  # the pairs (a, next) this batch completes, as _solve_chunk takes them
            b = after(a)
            if a in self._pairs or b is None or a not in self._views or b not in self._views:
                continue
            fa, fb = self._frames.get(a), self._frames.get(b)
            if fa is not None and fb is not None:
                self._pair(a, fa, b, fb)
        for i in near:  # a frame with flow on either side carries the texture term
            frame = self._frames.get(i)
            if frame is None or i in self._lins:
                continue
            sides = (self._pairs.get(before(i)), self._pairs.get(i))
            if any(p is not None and len(p.ids) for p in sides):
                self._lin(i, frame)

    def _forget_before(self, index: int) -> None:
        for store in (self._views, self._frames, self._lins, self._pairs):
            for old in [i for i in store if i < index]:
                del store[old]

    # -- one chunk ---------------------------------------------------------------------------

    def _smoothed_base(self, frames: list[_Frame | None], joined: np.ndarray) -> list:
        """The fit's parameters with fingers and expression smoothed (module smooth)."""
        s = self.refine_settings
        m = self.kmodel.model
        present = [f for f in frames if f is not None]
        if not present:
            return []
        fill = present[0]
        rows = [f if f is not None else fill for f in frames]
        theta = np.stack([np.asarray(f.fit.theta, float) for f in rows])
        sigma = np.stack([np.asarray(f.fit.sigma, float) for f in rows])
        for group in ("L_hand", "R_hand"):
            joints = [j for j in m.joint_groups.get(group, ()) if j not in self.layout.joints]
            if not joints:
                continue
            c = np.array([0.0 if f is None else f.conf[group] for f in frames])
            y = theta[:, joints].reshape(len(rows), -1)
            out = smooth_channels(y, c, s.hand_velocity, s.hand_accel, joined=joined)
            theta[:, joints] = out.reshape(len(rows), len(joints), 3)
        if sigma.shape[1]:
            c = np.array([0.0 if f is None else f.conf["face"] for f in frames])
            sigma = smooth_channels(sigma, c, s.face_velocity, s.face_accel, joined=joined)
        return [
            BodyParams(theta[k], np.asarray(f.fit.t, float), np.asarray(f.fit.phi), sigma[k])
            for k, f in enumerate(rows)
        ]

    def _anchors(self, base: list[BodyParams]) -> list[np.ndarray]:
        """The fit's body keypoints per frame, ``(B, 3)`` metres (the ``joints3d`` term)."""
        rows = self.kmodel.slices["body"]
        return [self.kmodel.keypoints(p)[rows] for p in base]

    def _solve_chunk(self, ctx: StageContext, chunk: int) -> dict[int, dict[str, Any]]:
        self._build()
        ch = self.chunking
        lo, hi = ch.window(chunk, len(self.selected))
        idx = self.selected[lo:hi]
        self._forget_before(idx[0])
        frames = [self._load(ctx, i) for i in idx]
        self._make_views(ctx, idx, frames)
        n = len(idx)
        pairs: list[PairFlow | None] = [None] * max(n - 1, 0)
        joined = np.zeros(max(n - 1, 0), bool)
        for k in range(n - 1):
            fa, fb = frames[k], frames[k + 1]
            if fa is None or fb is None:
                continue
            pair = self._pair(idx[k], fa, idx[k + 1], fb)
            pairs[k] = pair
            joined[k] = (pair is None or not pair.cut) and not switched(
                fa, fb, self.refine_settings.max_jump
            )
        # A frame is solved when its shot within the window spans at least three frames.
        solve = np.zeros(n, bool)
        start = 0
        for k in range(1, n + 1):
            if k == n or not joined[k - 1]:
                if k - start >= 3:
                    solve[start:k] = True
                start = k
        solve &= np.array([f is not None for f in frames])
        has_pair = np.zeros(n, bool)
        for k, pair in enumerate(pairs):
            if pair is not None and len(pair.ids):
                has_pair[k] = has_pair[k + 1] = True
        base = self._smoothed_base(frames, joined)
        s_w = self.refine_settings.weights
        result: WindowResult | None = None
        if base:
            wp = WindowProblem(
                base=base,
                problems=[(f or next(g for g in frames if g)).problem for f in frames],
                pairs=pairs,
                vertices=[
                    self._lin(i, f) if f is not None and has_pair[k] else None
                    for k, (i, f) in enumerate(zip(idx, frames, strict=True))
                ],
                joined=joined,
                solve=solve,
                fps=float(ctx.meta.fps) if ctx.meta.fps > 0 else 30.0,
                anchors=self._anchors(base) if s_w.joints3d > 0 else None,
            )
            result = self.solver.solve(wp)
        out: dict[int, dict[str, Any]] = {}
        first, last = chunk * ch.size, min((chunk + 1) * ch.size, len(self.selected))
        for pos in range(first, last):
            k = pos - lo
            frame = frames[k]
            if frame is None:
                continue
            params = result.params[k] if solve[k] else frame.fit
            incoming = pairs[k - 1] if k > 0 else None
            if not solve[k]:
                status = "fallback"
            elif (incoming is not None and len(incoming.ids)) or (
                k < n - 1 and pairs[k] is not None and len(pairs[k].ids)
            ):
                status = "tracked"
            else:
                status = "smoothed"
            out[idx[k]] = self._record(frame, params, status, incoming, result, idx)
        return out

    def _record(self, frame, params, status, incoming, result, idx) -> dict[str, Any]:
        fit = summarise(frame.problem, self.kmodel, params, ())
        record: dict[str, Any] = frame_record(self.kmodel, fit, frame.problem, warm=True)
        record.update(
            {
                "pof_source": np.asarray(frame.pof_source),
                "pose_prior": np.asarray(frame.pose_prior),
                "keypoint_defs": np.asarray(keypoint_kind(self.kmodel)),
                "refine_status": np.asarray(status),
                "n_tracked": np.int64(0 if incoming is None else len(incoming.ids)),
                "flow_median_px": np.float64(np.nan if incoming is None else incoming.median_flow),
                "flow_photometric": np.float64(
                    np.nan if incoming is None else incoming.photometric_ratio
                ),
                "refine_window": np.asarray([idx[0], idx[-1]], np.int64),
                "refine_cost": np.float64(np.nan if result is None else result.cost),
                "refine_nfev": np.int64(0 if result is None else result.iterations),
                "converged": np.asarray(status != "fallback"),
            }
        )
        return record

    # -- the frame ---------------------------------------------------------------------------

    def process(
        self,
        ctx: StageContext,
        index: int,
        image: np.ndarray | None,
        previous: dict[str, np.ndarray] | None,
    ) -> dict[str, Any]:
        pos = self.position[index]
        chunk = self.chunking.chunk_of(pos)
        if self._chunk is None or self._chunk[0] != chunk:
            self._chunk = None  # free the last chunk before solving the next
            self._chunk = (chunk, self._solve_chunk(ctx, chunk))
        record = self._chunk[1].get(index)
        if record is None:
            raise FrameError(f"frame {index} has no fit or detect result")
        return record
