"""The detect stage: one frame in, one ``WORK/detect/NNNNNN.npz`` record out.

Implements :class:`monocap.stage.Stage`. The tracker state (regions to look in next) is part
of each record, so a resumed run continues exactly as an uninterrupted one would.
"""

from __future__ import annotations

import dataclasses
import logging
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from monocap.detect import vis
from monocap.detect.card import NetworkCard, run_card_network
from monocap.detect.geometry import Roi
from monocap.detect.measure import BODY_PARTS, HAND_PARTS
from monocap.detect.multi import find_people
from monocap.detect.networks import DEFAULT_MODELS, DefaultNetworks, Model
from monocap.detect.people import pack
from monocap.detect.record import FrameDetection, PartResult
from monocap.detect.tracker import BodyFound, DetectSettings, TrackState, detect_parts, find_body
from monocap.errors import FrameError
from monocap.stage import FRAME_FAILURES, StageContext
from monocap.track.assign import TrackerSettings

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlugIn:
    """A plug-in network and its card; ``name`` (e.g. the file's digest) is fingerprinted."""

    model: Model
    card: NetworkCard
    name: str


def _with_plugin(
    part: PartResult, plug: PlugIn, image: np.ndarray, parts: np.ndarray, flip: bool
) -> PartResult:
    if part.roi is None:
        return part
    m = run_card_network(plug.model, plug.card, image, part.roi, parts, flip=flip)
    return dataclasses.replace(
        part,
        xy=m.xy,
        conf=m.conf,
        direction=m.direction,
        dir_conf=m.dir_conf,
        S=m.S,
        L=m.L,
        map_to_image=m.map_to_image,
    )


@dataclass(frozen=True)
class _Guess:
    """A body search started ahead for frame ``index`` from region ``body`` and ``age``."""

    index: int
    body: Roi | None
    age: int
    future: Future

    def matches(self, index: int, state: TrackState) -> bool:
        return index == self.index and state.body == self.body and state.age == self.age


class DetectStage:
    """Per-frame S, L and measurements for body, hands, feet and face."""

    name = "detect"
    version = 1
    needs_frames = True

    def __init__(
        self,
        nets: DefaultNetworks,
        settings: DetectSettings | None = None,
        body_plugin: PlugIn | None = None,
        hand_plugin: PlugIn | None = None,
        debug_vis: bool = False,
        model_ids: dict[str, str] | None = None,
        workers: int = 3,
        max_people: int = 1,
        tracker: TrackerSettings | None = None,
    ) -> None:
        if max_people < 0:
            raise ValueError(f"max_people must be >= 0 (0: everyone), got {max_people}")
        # 1: today's one-person tracker, records and fingerprints unchanged; otherwise the
        # person axis (detect/multi.py, docs/multi.md).
        self.max_people = max_people
        self.tracker = tracker or TrackerSettings()
        self.nets = nets
        self.detect_settings = settings or DetectSettings()
        self.body_plugin = body_plugin
        self.hand_plugin = hand_plugin
        self.debug_vis = debug_vis
        self.model_ids = dict(model_ids or DEFAULT_MODELS)
        # Both hands and the face run side by side (see DefaultNetworks.open(parallel=True)),
        # and the next frame's body search runs meanwhile (look_ahead).
        self.pool = None
        self.pose_pool = None
        if workers > 1:
            self.pool = ThreadPoolExecutor(workers, thread_name_prefix="detect")
            self.pose_pool = ThreadPoolExecutor(1, thread_name_prefix="detect-pose")
        self._ahead: tuple[int, np.ndarray] | None = None
        self._guess: _Guess | None = None

    def settings(self) -> dict[str, Any]:
        plug = {}
        for label, p in (("body_net", self.body_plugin), ("hand_net", self.hand_plugin)):
            if p is not None:
                plug[label] = {"name": p.name, "card": p.card.to_dict()}
        if self.max_people != 1:  # absent at 1, so that one-person fingerprints stay as they were
            plug["people"] = {"max_people": self.max_people, **self.tracker.to_dict()}
        # debug_vis is left out: pictures on the side do not change the records.
        return {**self.detect_settings.to_dict(), "models": self.model_ids, **plug}

    def input_fingerprint(self, ctx: StageContext, index: int) -> str:
        # The frame itself is fingerprinted by the driver; the camera shapes the 3D output.
        return repr(ctx.meta.camera.to_dict())

    def look_ahead(self, ctx: StageContext, index: int, image: np.ndarray | None) -> None:
        """The driver's hint that frame ``index`` (``image``) is processed next, right after
        the one about to be: its body search then starts as soon as this frame's body is
        found, while this frame's hands and face are measured. A hint only: the next frame
        uses that search only if it started from the very region and age its ``previous``
        record holds, so the records are the same with or without hints."""
        ok = image is not None and image.ndim == 3 and image.shape[2] == 3
        ok = ok and self.max_people == 1  # several people: each frame searched in turn
        self._ahead = (index, image) if ok and self.pose_pool is not None else None

    def _body(self, index: int, image: np.ndarray, state: TrackState) -> BodyFound:
        guess, self._guess = self._guess, None
        s = self.detect_settings
        if guess is not None and guess.matches(index, state):
            try:
                return guess.future.result()
            except FRAME_FAILURES:
                pass  # computed again below, where the failure is reported as usual
        return find_body(self.nets, image, state.body, state.age, s)

    def detect(
        self,
        ctx: StageContext,
        image: np.ndarray,
        previous: dict[str, np.ndarray] | None,
        index: int = -1,
    ) -> FrameDetection:
        """The frame's detection as a dataclass (what :meth:`process` writes)."""
        k = ctx.meta.camera.matrix()
        state = TrackState.from_record(previous)
        found = self._body(index, image, state)
        ahead, self._ahead = self._ahead, None
        if ahead is not None and self.pose_pool is not None:
            body, age = found.next_state()
            future = self.pose_pool.submit(
                find_body, self.nets, ahead[1], body, age, self.detect_settings
            )
            self._guess = _Guess(ahead[0], body, age, future)
        fd = detect_parts(self.nets, image, k, state, found, self.detect_settings, self.pool)
        return self._with_plugins(fd, image)

    def _with_plugins(self, fd: FrameDetection, image: np.ndarray) -> FrameDetection:
        if fd.presence <= 0:
            return fd
        if self.body_plugin is not None:
            fd = dataclasses.replace(
                fd, body=_with_plugin(fd.body, self.body_plugin, image, BODY_PARTS, False)
            )
        if self.hand_plugin is not None:
            flip = self.detect_settings.flip_right_hand
            fd = dataclasses.replace(
                fd,
                L_hand=_with_plugin(fd.L_hand, self.hand_plugin, image, HAND_PARTS, False),
                R_hand=_with_plugin(fd.R_hand, self.hand_plugin, image, HAND_PARTS, flip),
            )
        return fd

    def detect_people(
        self, ctx: StageContext, image: np.ndarray, previous: dict[str, np.ndarray] | None
    ) -> dict[str, np.ndarray]:
        """The record of every person in the frame (``max_people`` != 1), with the person
        axis of :mod:`monocap.detect.people`."""
        k = ctx.meta.camera.matrix()
        s = self.detect_settings
        pf = find_people(self.nets, image, previous, s, self.tracker, self.max_people)
        people = []
        for p in pf.people:
            fd = detect_parts(self.nets, image, k, p.state, p.found, s, self.pool)
            people.append((p.pid, self._with_plugins(fd, image).to_record()))
        empty = FrameDetection.empty(people=pf.detected).to_record()
        return pack(people, empty, pf.lost, pf.next_id)

    def process(
        self,
        ctx: StageContext,
        index: int,
        image: np.ndarray | None,
        previous: dict[str, np.ndarray] | None,
    ) -> dict[str, np.ndarray]:
        if image is None or image.ndim != 3 or image.shape[2] != 3:
            raise FrameError(f"frame {index}: no colour image to detect on")
        if self.max_people == 1:
            rec = self.detect(ctx, image, previous, index).to_record()
        else:
            rec = self.detect_people(ctx, image, previous)
        if self.debug_vis:
            folder = Path(ctx.work.stage_dir(self.name)) / "vis"
            folder.mkdir(parents=True, exist_ok=True)
            vis.write_overlay(folder / f"{index:06d}.png", image, rec)
        return rec
