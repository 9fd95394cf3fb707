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
    monkeypatch.setattr(ld, "candidates", lambda data: pools)
    kinds = ("sit", "reach", "sit")
    plan = ld.make_plan(Path("unused"), 7, seed=2, kinds=kinds, views=(0.0, 0.0, 1.0, 0.0))
    assert [p["kind"] for p in plan] == ["sit", "reach", "sit", "sit", "reach", "sit", "sit"]
    assert {_base(float(p["view"])) for p in plan} == {0.0}
    first = ld.make_plan(Path("unused"), 7, seed=0)
    assert {p["seed"] for p in plan}.isdisjoint(p["seed"] for p in first)
    assert [p["kind"] for p in first] == [ld.KINDS[i % len(ld.KINDS)] for i in range(7)]


def test_plan_rejects_unknown_kinds_and_bad_views(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="--kinds"):
        ld.main(["plan", str(tmp_path), "--out", str(tmp_path / "o"), "--kinds", "swim"])
    with pytest.raises(SystemExit, match="--views"):
        ld.main(["plan", str(tmp_path), "--out", str(tmp_path / "o"), "--views", "0.5,0.5"])
