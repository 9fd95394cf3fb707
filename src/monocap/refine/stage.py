"""The refine stage: frames + ``WORK/fit`` + ``WORK/detect`` in, ``WORK/refine`` out.

Implements :class:`monocap.stage.Stage`. Frame i+1 is refined from frame i's refined
result (the driver's ``previous``), so the recursion restarts wherever ``previous`` is
missing: at the first frame of a run or shard, after a failed frame, and after a frame
whose tracking failed (its fit result, flagged, is the new start).

Chunks (``--chunk N --overlap O``). The selected frames are cut into chunks of N; chunk c
restarts the recursion. To hide the seam, the last O frames of chunk c-1 are blended
from its own chain A into chain B, the chain that starts cold (from the fit) O frames
before chunk c and that chunk c continues. Chain B over the overlap depends only on those
O frames, so both chunks compute it and chunks can run as separate jobs (shards are cut
at chunk boundaries) with results identical to one uninterrupted run.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from monocap.body.model import BodyParams
from monocap.errors import FrameError
from monocap.fit.measurements import DETECT_FIELDS, from_detect
from monocap.fit.model import KeypointModel
from monocap.fit.objective import build_problem
from monocap.fit.solver import summarise
from monocap.fit.stage import frame_record
from monocap.io.sources import Frame
from monocap.refine.tracking import RefineSettings, StepResult, Tracker
from monocap.stage import Shard, StageContext

log = logging.getLogger(__name__)

PARAM_FIELDS = ("theta", "t", "phi", "sigma")


@dataclass(frozen=True)
class Chunking:
    """``size`` frames per chunk (0: one chunk) and ``overlap`` blended frames at seams."""

    size: int = 0
    overlap: int = 5

    def chunk_of(self, position: int) -> int:
        return position // self.size if self.size else 0

    def is_chunk_start(self, position: int) -> bool:
        return self.size > 0 and position > 0 and position % self.size == 0

    def blend_weight(self, position: int, n_frames: int) -> float | None:
        """Weight of chain B at ``position`` when it lies in a seam's overlap, else None."""
        if not self.size or self.overlap < 1:
            return None
        nxt = (self.chunk_of(position) + 1) * self.size
        if nxt >= n_frames or position < nxt - self.overlap:
            return None
        return (position - (nxt - self.overlap) + 1) / (self.overlap + 1)

    def shard_blocks(self, indices: list[int], shard: Shard) -> list[int]:
        """This shard's part of ``indices``, cut at chunk boundaries."""
        if not self.size:
            return shard.take(indices)
        chunks = [indices[i : i + self.size] for i in range(0, len(indices), self.size)]
        return [i for c in shard.take(chunks) for i in c]


def params_of(rec: dict[str, np.ndarray], prefix: str = "") -> BodyParams:
    """Parameters stored in a fit/refine record (float64), optionally prefixed fields."""
    return BodyParams(*(np.asarray(rec[prefix + f], np.float64) for f in PARAM_FIELDS))


def blend(a: BodyParams, b: BodyParams, w: float) -> BodyParams:
    """(1 - w) a + w b, per parameter (small angles apart: a linear blend suffices)."""
    mix = [
        (1 - w) * np.asarray(x) + w * np.asarray(y)
        for x, y in zip((a.theta, a.t), (b.theta, b.t), strict=True)
    ]
    return BodyParams(mix[0], mix[1], a.phi, a.sigma)


class RefineStage:
    """Texture-consistency tracking after the fit (module docstring)."""

    name = "refine"
    version = 1
    needs_frames = True

    def __init__(
        self,
        kmodel: KeypointModel,
        model_name: str,
        settings: RefineSettings | None = None,
        chunking: Chunking | None = None,
        selected: list[int] | None = None,
    ) -> None:
        self.kmodel = kmodel
        self.model_name = model_name
        self.refine_settings = settings or RefineSettings()
        self.chunking = chunking or Chunking()
        self.selected = list(selected or [])
        self.position = {i: p for p, i in enumerate(self.selected)}
        self._tracker: Tracker | None = None
        self._images: dict[int, np.ndarray] = {}

    @property
    def tracker(self) -> Tracker:
        if self._tracker is None:  # built on first use: a fully resumed run needs none
            self._tracker = Tracker(self.kmodel, self.refine_settings)
        return self._tracker

    def settings(self) -> dict[str, Any]:
        return {
            "model": self.model_name,
            "refine": self.refine_settings.to_dict(),
            "chunk": self.chunking.size,
            "overlap": self.chunking.overlap,
        }

    def input_fingerprint(self, ctx: StageContext, index: int) -> str:
        fit = ctx.load("fit", index, ("fingerprint",))
        det = ctx.load("detect", index, ("fingerprint",))
        fp = [("missing" if r is None else str(r["fingerprint"])) for r in (fit, det)]
        return f"fit={fp[0]}|detect={fp[1]}|position={self.position.get(index, -1)}"

    # -- inputs ------------------------------------------------------------------------------

    def _image(self, ctx: StageContext, index: int) -> np.ndarray:
        if index not in self._images:
            item = next(iter(ctx.source.iter_frames([index])))
            if not isinstance(item, Frame):
                raise FrameError(f"frame {index} cannot be read again: {item}")
            self._remember(index, item.image)
        return self._images[index]

    def _remember(self, index: int, image: np.ndarray) -> None:
        self._images[index] = image
        keep = self.chunking.overlap + 2
        for old in sorted(self._images)[:-keep]:
            del self._images[old]

    def _inputs(self, ctx: StageContext, index: int):
        fit = ctx.load("fit", index)
        det = ctx.load("detect", index, DETECT_FIELDS)
        if fit is None or det is None:
            raise FrameError(f"frame {index} has no {'fit' if fit is None else 'detect'} result")
        cam = ctx.meta.camera
        upper = "on" if bool(fit.get("upper_body_only", False)) else "off"
        problem = build_problem(
            from_detect(det),
            (cam.fx, cam.fy, cam.cx, cam.cy),
            self.kmodel.model.prior,
            ctx.meta.image_size,
            upper_body=upper,
        )
        return params_of(fit), problem

    def _z(self, params: BodyParams) -> np.ndarray:
        return self.kmodel.keypoints(params)[self.kmodel.slices["body"], 2]

    def _advance(
        self,
        ctx,
        index_prev: int,
        params_prev: BodyParams,
        index: int,
        image: np.ndarray,
        inputs=None,
    ) -> StepResult:
        """One tracking step into frame ``index``; ``inputs`` its (fit params, problem)."""
        fit_params, problem = inputs if inputs is not None else self._inputs(ctx, index)
        return self.tracker.step(
            self._image(ctx, index_prev),
            params_prev,
            image,
            fit_params,
            problem,
            self._z(params_prev),
        )

    def _chain_b(self, ctx: StageContext, start: int, upto: int) -> BodyParams:
        """Chain B at selected position ``upto``, recomputed from its cold ``start``."""
        idx = self.selected[start]
        params, _ = self._inputs(ctx, idx)
        for pos in range(start + 1, upto + 1):
            nxt = self.selected[pos]
            params = self._advance(ctx, idx, params, nxt, self._image(ctx, nxt)).params
            idx = nxt
        return params

    # -- the frame ---------------------------------------------------------------------------

    def process(
        self,
        ctx: StageContext,
        index: int,
        image: np.ndarray | None,
        previous: dict[str, np.ndarray] | None,
    ) -> dict[str, Any]:
        self._remember(index, image)
        pos = self.position[index]
        ch = self.chunking
        inputs = self._inputs(ctx, index)
        fit_params, problem = inputs
        prev_idx = int(previous["frame_index"]) if previous is not None else None
        if previous is not None and prev_idx != self.selected[pos - 1]:
            previous = None
        status, reason, step = "start", "", None
        if ch.is_chunk_start(pos) and ch.overlap > 0:
            # Continue chain B, which the previous chunk blended into over its last frames.
            prev_b = (
                params_of(previous, "chain_b_")
                if previous is not None and "chain_b_theta" in previous
                else self._chain_b(ctx, pos - ch.overlap, pos - 1)
            )
            step = self._advance(ctx, self.selected[pos - 1], prev_b, index, image, inputs)
        elif previous is not None and not ch.is_chunk_start(pos):
            step = self._advance(ctx, prev_idx, params_of(previous, "chain_"), index, image, inputs)
        chain = fit_params if step is None else step.params
        if step is not None:
            status = "fallback" if step.fallback else "tracked"
            reason = step.reason
        out_params = chain
        record: dict[str, Any] = {}
        w = ch.blend_weight(pos, len(self.selected))
        if w is not None:
            b_start = (ch.chunk_of(pos) + 1) * ch.size - ch.overlap
            if pos == b_start:
                chain_b = fit_params  # chain B starts cold here
            elif previous is None or "chain_b_theta" not in previous:
                chain_b = self._chain_b(ctx, b_start, pos)
            else:
                chain_b = self._advance(
                    ctx, prev_idx, params_of(previous, "chain_b_"), index, image, inputs
                ).params
            out_params = blend(chain, chain_b, w)
            record.update(
                {f"chain_b_{f}": getattr(chain_b, f).astype(np.float64) for f in PARAM_FIELDS}
            )
        fit = summarise(problem, self.kmodel, out_params, ())
        record.update(frame_record(self.kmodel, fit, problem, warm=step is not None))
        record.update(
            {f"chain_{f}": np.asarray(getattr(chain, f), np.float64) for f in PARAM_FIELDS}
        )
        flow = None if step is None else step.flow
        record.update(
            {
                "refine_status": np.asarray(status),
                "refine_reason": np.asarray(reason),
                "blend_weight": np.float64(np.nan if w is None else w),
                "n_tracked": np.int64(0 if step is None else step.n_tracked),
                "flow_median_px": np.float64(np.nan if flow is None else flow.median_flow),
                "flow_photometric": np.float64(np.nan if flow is None else flow.photometric_ratio),
                "refine_cost": np.float64(np.nan if step is None else step.cost),
                "refine_nfev": np.int64(0 if step is None else step.nfev),
                "converged": np.asarray(step is None or not step.fallback),
            }
        )
        return record
