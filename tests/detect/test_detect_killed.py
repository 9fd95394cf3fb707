"""detect killed with SIGKILL and started again writes the files of an uninterrupted run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

CLIP = Path(__file__).resolve().parents[2] / "examples" / "synthetic"


def test_killed_detect_resumes_to_identical_files(tmp_path, default_models, kill_when_written):
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    base = [
        sys.executable,
        "-m",
        "monocap.cli.app",
        "detect",
        str(CLIP / "frames"),
        "--intrinsics",
        str(CLIP / "camera.json"),
        "--fps",
        "25",
        "--quiet",
        "--out",
    ]
    assert subprocess.run([*base, str(clean)], timeout=300).returncode == 0
    proc = subprocess.Popen([*base, str(killed)])
    assert kill_when_written(proc, killed / "detect", "*.npz", 5) < 24
    assert subprocess.run([*base, str(killed)], timeout=300).returncode == 0
    names = sorted(p.name for p in (clean / "detect").glob("*.npz"))
    assert len(names) == 24
    for name in names:
        assert (killed / "detect" / name).read_bytes() == (clean / "detect" / name).read_bytes()
