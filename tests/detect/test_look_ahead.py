"""The next frame's body search started early (DetectStage.look_ahead) changes no record."""

from __future__ import annotations

import dataclasses

import cv2
import pytest

from monocap.cli.common import context_for_source
from monocap.detect.stage import DetectStage
from monocap.errors import FrameError
from monocap.stage import run_stage

from . import fakes

W, H = 320, 400
# Tracked, lost (empty frame), found again, tracked; a jump the tracker must follow.
CENTRES = [(160, 210), (163, 212), None, (150, 205), (152, 206), (230, 150), (232, 152)]


@pytest.fixture
def frames(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for i, c in enumerate(CENTRES):
        cv2.imwrite(str(d / f"{i:03d}.png"), fakes.scene(W, H, c))
    return d


class Counting:
    def __init__(self, model) -> None:
        self.model, self.calls = model, 0

    def infer(self, inputs):
        self.calls += 1
        return self.model.infer(inputs)


class FailsAt(DetectStage):
    """Frame ``bad`` fails after its body was found, so its look-ahead guess is stale."""

    def __init__(self, bad: int, **kw) -> None:
        nets = fakes.fake_networks()
        self.pose = Counting(nets.pose_landmarks)
        super().__init__(dataclasses.replace(nets, pose_landmarks=self.pose), **kw)
        self.bad = bad
        self.hints = 0

    def look_ahead(self, ctx, index, image) -> None:
        self.hints += 1
        super().look_ahead(ctx, index, image)

    def process(self, ctx, index, image, previous):
        out = super().process(ctx, index, image, previous)
        if index == self.bad:
            raise FrameError("made to fail")
        return out


def _records(frames, work, stage) -> dict[str, bytes]:
    ctx = context_for_source(str(frames), work)
    run_stage(stage, ctx, ctx.meta.selected(), progress=False)
    return {p.name: p.read_bytes() for p in sorted((work / "detect").glob("*.npz"))}


@pytest.mark.parametrize("bad", [-1, 1, 4])
def test_look_ahead_gives_the_same_records_as_one_frame_at_a_time(frames, tmp_path, bad) -> None:
    ahead = FailsAt(bad)  # pools: hints taken
    alone = FailsAt(bad, workers=1)  # no pools: hints ignored, everything in order
    got = _records(frames, tmp_path / "ahead", ahead)
    want = _records(frames, tmp_path / "alone", alone)
    assert ahead.hints == alone.hints == len(CENTRES) - 1
    assert got == want
    assert len(got) == len(CENTRES) - (bad >= 0)
    # The guesses were used: only the failed frame's successor searched twice.
    assert ahead.pose.calls == alone.pose.calls + (bad >= 0)


def test_a_resumed_run_with_hints_matches(frames, tmp_path) -> None:
    work = tmp_path / "work"
    full = _records(frames, work, FailsAt(-1))
    for name in ("000003.npz", "000004.npz", "000006.npz"):
        (work / "detect" / name).unlink()
    assert _records(frames, work, FailsAt(-1)) == full
