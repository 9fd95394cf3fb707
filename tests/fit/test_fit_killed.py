"""A fit killed with SIGKILL and started again writes the files of an uninterrupted one."""

from __future__ import annotations

import shutil
import subprocess
import sys

from synthetic_work import make_work


def test_killed_fit_resumes_to_identical_files(tmp_path, kill_when_written):
    work, *_ = make_work(tmp_path / "src", n=10, seed=4)
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    for d in (clean, killed):
        shutil.copytree(work.root, d, ignore=shutil.ignore_patterns("fit"))
    cmd = [sys.executable, "-m", "monocap.cli.app", "fit", "--quiet"]
    assert subprocess.run([*cmd, str(clean)], timeout=600).returncode == 0
    proc = subprocess.Popen([*cmd, str(killed)])
    assert kill_when_written(proc, killed / "fit", "0*.npz", 3, timeout=300) < 10
    assert subprocess.run([*cmd, str(killed)], timeout=600).returncode == 0
    for name in ["shape.npz"] + [f"{f:06d}.npz" for f in range(10)]:
        assert (killed / "fit" / name).read_bytes() == (clean / "fit" / name).read_bytes(), name
