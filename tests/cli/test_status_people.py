"""`monocap status` of a capture of several people: the frames of each person per stage."""

from __future__ import annotations

import sys
from pathlib import Path

from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "export"))
from export_workdata import default_model
from people_workdata import make_people_work

from monocap.cli.app import app


def test_status_counts_each_persons_frames(tmp_path: Path) -> None:
    work = make_people_work(tmp_path, default_model(), n_frames=4)
    res = CliRunner().invoke(app, ["status", str(work.root)])
    assert res.exit_code == 0, res.output
    assert "fit frames per person (track: frames): 2: 4, 5: 2" in res.output
