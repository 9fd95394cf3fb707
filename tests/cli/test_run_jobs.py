"""`monocap run --jobs 2` (refine windows in worker processes while fit goes on) writes the
bytes of the sequential run, and refine's shards write them too."""

from __future__ import annotations

import shutil
from pathlib import Path

from typer.testing import CliRunner

from monocap.cli.app import app

REFINE = ["--chunk", "3", "--overlap", "1", "--vertices", "60"]


def _files(work: Path, stage: str) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((work / stage).glob("*.npz"))}


def _ok(*args: str) -> None:
    quiet = [] if args[0] == "synth" else ["--quiet"]
    res = CliRunner().invoke(app, [*args, *quiet])
    assert res.exit_code == 0, res.output


def test_jobs_and_shards_write_the_sequential_files(tmp_path, default_models) -> None:
    clip = tmp_path / "clip"
    _ok("synth", str(clip), "--frames", "8", "--size", "320x240", "--seed", "3")
    frames, cam = str(clip / "frames"), str(clip / "camera.json")
    seq, par, shard = tmp_path / "seq", tmp_path / "par", tmp_path / "shard"
    _ok("run", frames, "--out", str(seq), "--intrinsics", cam, *REFINE)
    _ok("run", frames, "--out", str(par), "--intrinsics", cam, *REFINE, "--jobs", "2")
    for stage in ("detect", "fit", "refine"):
        want = _files(seq, stage)
        assert len(want) >= 6, stage  # the person is found and fitted in (nearly) every frame
        assert _files(par, stage) == want, stage
    # Refine's chunks as separate jobs, on the sequential run's detect and fit.
    shutil.copytree(seq, shard, ignore=shutil.ignore_patterns("refine"))
    for k in (3, 1, 2):
        _ok("refine", str(shard), *REFINE, "--shard", f"{k}/3")
    assert _files(shard, "refine") == _files(seq, "refine")
