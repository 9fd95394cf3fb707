"""tools/lifter_detected.py's plan: the view weights and the motion kinds it cycles."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))

import lifter_detected as ld  # noqa: E402


def _base(angle: float) -> float:
    """The base view (0, 40, 90, 180) nearest to an azimuth, either side."""
    a = min(angle, 360.0 - angle)
    return min((0.0, 40.0, 90.0, 180.0), key=lambda b: abs(a - b))


class _NoJitter:
    """A generator whose uniform draws are numpy's and whose normal draws are 0, so that
    every azimuth is a base view exactly."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def random(self) -> float:
        return float(self.rng.random())

    def normal(self, loc: float, scale: float) -> float:
        return loc


@pytest.mark.parametrize("which", range(4))
def test_view_angle_draws_only_the_weighted_view(which: int) -> None:
    weights = tuple(1.0 if i == which else 0.0 for i in range(4))
    rng = _NoJitter(3)
    want = (90.0, 40.0, 0.0, 180.0)[which]
    got = {_base(ld.view_angle(rng, weights)) for _ in range(200)}
    assert got == {want}


def test_view_angle_default_mix() -> None:
    rng = _NoJitter(5)
    bases = [_base(ld.view_angle(rng)) for _ in range(4000)]
    share = {b: bases.count(b) / len(bases) for b in (90.0, 40.0, 0.0, 180.0)}
    # side 0.35, three-quarter 0.35, front 0.15, back 0.15
    assert share[90.0] == pytest.approx(0.35, abs=0.04)
    assert share[40.0] == pytest.approx(0.35, abs=0.04)
    assert share[0.0] == pytest.approx(0.15, abs=0.03)
    assert share[180.0] == pytest.approx(0.15, abs=0.03)


def test_plan_cycles_the_kinds_and_moves_render_seeds(monkeypatch: pytest.MonkeyPatch) -> None:
    pools = {k: [(f"01_0{i}", 10 * i) for i in range(1, 4)] for k in ld.KINDS}
    monkeypatch.setattr(ld, "candidates", lambda data, split="train": pools)
    kinds = ("sit", "reach", "sit")
    plan = ld.make_plan(Path("unused"), 7, seed=2, kinds=kinds, views=(0.0, 0.0, 1.0, 0.0))
    assert [p["kind"] for p in plan] == ["sit", "reach", "sit", "sit", "reach", "sit", "sit"]
    assert {_base(float(p["view"])) for p in plan} == {0.0}
    first = ld.make_plan(Path("unused"), 7, seed=0)
    assert {p["seed"] for p in plan}.isdisjoint(p["seed"] for p in first)
    assert [p["kind"] for p in first] == [ld.KINDS[i % len(ld.KINDS)] for i in range(7)]


def test_plan_records_its_split_and_render_refuses_other_subjects(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from monocap.mocap.split import TEST_SUBJECTS, VALIDATION_SUBJECTS

    with pytest.raises(ValueError, match="split"):
        ld.candidates(tmp_path, "validation")
    seen = []
    pools = {k: [("01_01", 0)] for k in ld.KINDS}
    monkeypatch.setattr(ld, "candidates", lambda data, split: seen.append(split) or pools)
    plan = ld.make_plan(Path("unused"), 2, seed=0, split="test")
    assert seen == ["test"] and {p["split"] for p in plan} == {"test"}
    test_clip = f"{int(TEST_SUBJECTS[0]):02d}_01"
    val_clip = f"{int(VALIDATION_SUBJECTS[0]):02d}_01"
    out = tmp_path / "m.npz"
    for clip, split in ((test_clip, "train"), (val_clip, "test"), (val_clip, "validation")):
        with pytest.raises(SystemExit, match="subject's clip"):
            ld.retarget_split_segment(tmp_path, clip, 0, out, split)
    assert not out.exists()


def test_plan_rejects_unknown_kinds_and_bad_views(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="--kinds"):
        ld.main(["plan", str(tmp_path), "--out", str(tmp_path / "o"), "--kinds", "swim"])
    with pytest.raises(SystemExit, match="--views"):
        ld.main(["plan", str(tmp_path), "--out", str(tmp_path / "o"), "--views", "0.5,0.5"])


def _facing_person(frames: int) -> tuple[np.ndarray, np.ndarray]:
    """A person facing the camera (their left on the image's right) walking slowly right:
    ``uv (F, K, 2)`` px, ``conf (F, K)``, the lifter's keypoint order."""
    from monocap.lift import normalise as nz

    side = {"L": 1.0, "R": -1.0}
    height = {"nose": 0, "eye": 5, "ear": 5, "neck": 25, "shoulder": 30, "elbow": 80,
              "wrist": 125, "hip": 130, "knee": 210, "ankle": 290, "heel": 295,
              "big_toe": 300, "small_toe": 300}  # fmt: skip
    width = {"eye": 8, "ear": 16, "shoulder": 40, "elbow": 48, "wrist": 50, "hip": 25,
             "knee": 24, "ankle": 22, "heel": 22, "big_toe": 30, "small_toe": 40}  # fmt: skip
    base = np.zeros((nz.N_KEYPOINTS, 2))
    for k, name in enumerate(nz.KEYPOINT_NAMES):
        if name in ("nose", "neck"):
            base[k] = (0.0, height[name])
        else:
            s, part = name.split("_", 1)
            base[k] = (side[s] * width[part], height[part])
    uv = base[None] + np.array([320.0, 40.0]) + np.arange(frames)[:, None, None] * [2.0, 0.0]
    return uv, np.full((frames, nz.N_KEYPOINTS), 0.95)


def test_as_fit_reads_relabels_a_swapped_run_and_masks_outside() -> None:
    from monocap.fit import swaps

    uv, conf = _facing_person(36)
    bad_uv, bad_conf = uv.copy(), conf.copy()
    run = np.zeros(36, dtype=bool)
    run[10:14] = True
    bad_uv[run], bad_conf[run] = swaps.mirror_rows(uv[run], conf[run])
    got_uv, got_conf, states = ld.as_fit_reads(bad_uv, bad_conf, (640, 360))
    np.testing.assert_array_equal(states, run)
    np.testing.assert_allclose(got_uv, uv)
    # The feet (v 335-340 px) are inside a 360-px image, outside a 333-px one (ankles: 330).
    np.testing.assert_allclose(got_conf, conf)
    _, cut, _ = ld.as_fit_reads(bad_uv, bad_conf, (640, 333))
    assert np.all(cut[:, 18:] == 0) and np.all(cut[:, :18] == conf[:, :18])
    kept_uv, _, none = ld.as_fit_reads(bad_uv, bad_conf, (640, 360), relabel=False)
    assert not none.any()
    np.testing.assert_allclose(kept_uv, bad_uv)
