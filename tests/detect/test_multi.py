"""Several people (--max-people): every disc of the toy world found, identities kept."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.detect import networks
from monocap.detect.networks import DefaultNetworks
from monocap.detect.people import persons
from monocap.io.npz import read_npz

from . import fakes

W, H = 800, 400
A, B, C = (200, 210), (600, 210), (400, 160)
# A and B move; B is hidden on frames 3-4 and comes back; C enters on frame 6.
SCENES = [[A, B], [A, B], [A, B], [A], [A], [A, B], [A, B, C], [A, B, C]]
SHIFT = np.array([3.0, 1.0])  # pixels per frame, every disc


def _scene(i: int, people: list[tuple[int, int]]) -> np.ndarray:
    img = np.zeros((H, W, 3), np.uint8)
    for c in people:
        img = np.maximum(img, fakes.scene(W, H, tuple(np.asarray(c) + i * SHIFT)))
    return img


class FakeDetectorOfMany(fakes.FakeDetector):
    """One detection per bright blob of the letterboxed frame (the fake of fakes.py sees
    only the centroid of all of them)."""

    def infer(self, inputs: dict) -> dict:
        self.calls += 1
        boxes = np.zeros((1, len(self.anchors), 12), np.float32)
        scores = np.full((1, len(self.anchors), 1), -20.0, np.float32)
        mask = (inputs["input_1"][0].mean(axis=-1) > 0.0).astype(np.uint8)
        n, _, stats, centroids = cv2.connectedComponentsWithStats(mask)
        for k in range(1, n):
            c, r = centroids[k], float(np.sqrt(stats[k, cv2.CC_STAT_AREA] / np.pi))
            cn = (c + 0.5) / 224
            i = int(np.argmin(((self.anchors - cn) ** 2).sum(1)))
            a = self.anchors[i]
            boxes[0, i, :4] = [*(cn - a) * 224, 4 * r, 4 * r]
            kp1 = cn + np.array([0.0, -fakes.SCALE_POINTS * r / 224])
            boxes[0, i, 4:8] = [*(cn - a) * 224, *(kp1 - a) * 224]
            scores[0, i, 0] = 8.0 - 0.1 * k
        return {"Identity": boxes, "Identity_1": scores}


def _nets() -> DefaultNetworks:
    return dataclasses.replace(fakes.fake_networks(), pose_detector=FakeDetectorOfMany())


@pytest.fixture
def frames(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for i, people in enumerate(SCENES):
        cv2.imwrite(str(d / f"{i:03d}.png"), _scene(i, people))
    return d


@pytest.fixture
def fake_open(monkeypatch):
    monkeypatch.setattr(DefaultNetworks, "open", staticmethod(lambda d=None, **k: _nets()))
    monkeypatch.setattr(networks, "default_model_ids", lambda d=None: {"fake": "fake:0"})


def _detect(*args: str):
    res = CliRunner().invoke(app, ["detect", *args, "--quiet"])
    assert res.exit_code == 0, res.output
    return res


def _records(work) -> list[dict]:
    return [read_npz(f) for f in sorted((work / "detect").glob("*.npz"))]


def _where(rec) -> dict[int, np.ndarray]:
    """{track id: hip centre} of a record's people."""
    return {pid: p["body_landmarks"][23:25].mean(axis=0) for pid, p in persons(rec)}


def test_every_person_tracked_through_a_short_occlusion_and_an_entry(frames, tmp_path, fake_open):
    work = tmp_path / "work"
    _detect(str(frames), "--out", str(work), "--max-people", "0")
    recs = _records(work)
    ids = [sorted(_where(r)) for r in recs]
    assert ids == [[0, 1], [0, 1], [0, 1], [0], [0], [0, 1], [0, 1, 2], [0, 1, 2]]
    for i, rec in enumerate(recs):
        truth = {0: A, 1: B, 2: C}
        for pid, hip in _where(rec).items():
            np.testing.assert_allclose(hip, np.asarray(truth[pid]) + i * SHIFT, atol=1.0)
    # While B is out of view the tracker remembers it, and the flat fields are person 0.
    assert recs[3]["lost_ids"].tolist() == [1] and recs[4]["lost_frames"].tolist() == [2]
    assert int(recs[7]["next_person_id"]) == 3
    np.testing.assert_array_equal(recs[6]["body_xy"], persons(recs[6])[0][1]["body_xy"])
    assert recs[6]["extra_body_S"].shape[0] == 2


def test_multi_resumes_identically(frames, tmp_path, fake_open):
    work = tmp_path / "work"
    _detect(str(frames), "--out", str(work), "--max-people", "0")
    before = {f.name: f.read_bytes() for f in sorted((work / "detect").glob("*.npz"))}
    for i in (2, 4, 6):
        (work / "detect" / f"{i:06d}.npz").unlink()
    _detect(str(frames), "--out", str(work), "--max-people", "0")
    after = {f.name: f.read_bytes() for f in sorted((work / "detect").glob("*.npz"))}
    assert after == before


def test_max_people_caps_and_prefers_continuing_tracks(frames, tmp_path, fake_open):
    work = tmp_path / "work"
    _detect(str(frames), "--out", str(work), "--max-people", "2")
    ids = [sorted(_where(r)) for r in _records(work)]
    assert ids == [[0, 1], [0, 1], [0, 1], [0], [0], [0, 1], [0, 1], [0, 1]]


def test_max_people_1_is_todays_detect_byte_for_byte(frames, tmp_path, fake_open):
    plain, one = tmp_path / "plain", tmp_path / "one"
    _detect(str(frames), "--out", str(plain))
    _detect(str(frames), "--out", str(one), "--max-people", "1")
    a = {f.name: f.read_bytes() for f in sorted((plain / "detect").glob("*.npz"))}
    b = {f.name: f.read_bytes() for f in sorted((one / "detect").glob("*.npz"))}
    assert a == b and len(a) == len(SCENES)
    assert "person_ids" not in read_npz(plain / "detect" / "000000.npz")


def test_negative_max_people_is_a_usage_error(frames, tmp_path, fake_open):
    res = CliRunner().invoke(
        app, ["detect", str(frames), "--out", str(tmp_path / "w"), "--max-people", "-1"]
    )
    assert res.exit_code == 2 and "--max-people" in res.output


def _close_pair(tmp_path, name: str):
    a, b = np.array([300.0, 210.0]), np.array([460.0, 210.0])
    d = tmp_path / name
    d.mkdir()
    for i in range(4):
        img = np.maximum(
            fakes.scene(W, H, tuple(a + i * SHIFT)), fakes.scene(W, H, tuple(b + i * SHIFT))
        )
        cv2.imwrite(str(d / f"{i:03d}.png"), img)
    return d, a, b


def test_people_already_found_are_masked_out_of_a_crop(tmp_path, fake_open, monkeypatch):
    """Two discs close enough that each one's crop holds both: the fake landmark network,
    like the real one given two people, answers with a mix (the centroid of both). With the
    other people painted over, each crop finds its own person once the tracks exist (on
    frame 0 the detections' crops see both); without, the mix goes on."""
    from monocap.detect import stage
    from monocap.track.assign import TrackerSettings

    d, a, b = _close_pair(tmp_path, "close")
    work = tmp_path / "work"
    _detect(str(d), "--out", str(work), "--max-people", "0")
    for i, rec in enumerate(_records(work)[1:], start=1):
        found = sorted(_where(rec).values(), key=lambda p: p[0])
        np.testing.assert_allclose(found, [a + i * SHIFT, b + i * SHIFT], atol=1.0)
    monkeypatch.setattr(stage, "TrackerSettings", lambda: TrackerSettings(mask_others=False))
    plain = tmp_path / "plain"
    _detect(str(d), "--out", str(plain), "--max-people", "0")
    last = sorted(_where(_records(plain)[-1]).values(), key=lambda p: p[0])
    assert len(last) < 2 or np.abs(np.asarray(last) - [a + 3 * SHIFT, b + 3 * SHIFT]).max() > 10
