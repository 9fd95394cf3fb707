"""examples/python_api.py runs as documented, on the first frames of the bundled clip."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from monocap.io.workdir import WorkDir

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_python_api_example_runs(tmp_path, default_models):
    frames = tmp_path / "frames"
    frames.mkdir()
    for path in sorted((EXAMPLES / "synthetic" / "frames").iterdir())[:3]:
        shutil.copy(path, frames / path.name)
    work = tmp_path / "work"
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "python_api.py"), str(frames), str(work)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert "refine: 3 computed, 0 failed" in done.stdout
    assert "theta (" in done.stdout
    assert "refine: body 2D distance to detections " in done.stdout
    assert (work / "eval-self.json").is_file()
    assert WorkDir(work).frame_indices("refine") == [0, 1, 2]
