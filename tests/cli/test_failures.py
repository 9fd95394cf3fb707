"""Only data problems become failed frames; a bug ends the run, in one line or a traceback."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.errors import FrameError
from monocap.pipeline.context import context_for_source
from monocap.stage import run_stage


class Failing:
    """Frame 1 fails with ``error``; the others succeed."""

    name = "toy"
    version = 1
    needs_frames = False

    def __init__(self, error: Exception) -> None:
        self.error = error

    def settings(self) -> dict:
        return {}

    def input_fingerprint(self, ctx, index: int) -> str:
        return ""

    def process(self, ctx, index, image, previous):
        if index == 1:
            raise self.error
        return {"value": np.float64(index)}


@pytest.mark.parametrize(
    "error", [FrameError("no person"), np.linalg.LinAlgError("Singular matrix")]
)
def test_data_problems_become_failed_frames(image_dir: Path, tmp_path: Path, error):
    ctx = context_for_source(str(image_dir), tmp_path / "w")
    report = run_stage(Failing(error), ctx, [0, 1, 2], progress=False)
    assert report.computed == 2 and list(report.failed) == [1]
    assert ctx.work.frame_indices("toy") == [0, 2]


@pytest.mark.parametrize("error", [ValueError("operands could not be broadcast"), KeyError("x")])
def test_a_bug_ends_the_run(image_dir: Path, tmp_path: Path, error):
    ctx = context_for_source(str(image_dir), tmp_path / "w")
    with pytest.raises(type(error)):
        run_stage(Failing(error), ctx, [0, 1, 2], progress=False)
    assert ctx.work.frame_indices("toy") == [0]  # nothing recorded as a failed frame
    assert not list((tmp_path / "w" / "toy").glob("*.failed.json"))


def _buggy_fit(*args, **kwargs):
    raise ValueError("shapes (3,) and (4,) not aligned")


def test_cli_prints_a_bug_in_one_line_or_its_traceback(monkeypatch, tmp_path: Path):
    monkeypatch.setattr("monocap.cli.fit.run_fit", _buggy_fit)
    runner = CliRunner()
    res = runner.invoke(app, ["fit", str(tmp_path)])
    assert res.exit_code == 70
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("monocap: internal error: ValueError: shapes")
    assert "--debug" in lines[0] and "Traceback" not in res.output
    res = runner.invoke(app, ["--debug", "fit", str(tmp_path)])
    assert isinstance(res.exception, ValueError)
    res = runner.invoke(app, ["fit", str(tmp_path)])  # --debug does not stick
    assert res.exit_code == 70
