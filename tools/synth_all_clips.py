"""Check that ``monocap synth --motion CLIP.npz`` renders every clip of a CMU split.

Usage::

    python tools/retarget_cmu.py DATA --out build/cmu-retarget-step24 --split test --step 24
    python tools/synth_all_clips.py build/cmu-retarget-step24 --split test

Each retargeted clip is rendered whole (every stored frame once, at the clip's own rate) at
a small size with the default ``--travel keep``, so a root that walks out of the image is
exercised; the command runs in this process (typer's runner), exactly as on the command
line. Prints one line per clip that failed (exit code and the last line of its output) and
a count; exits 1 if any failed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from typer.testing import CliRunner

from monocap.cli.app import app
from monocap.mocap.clipfile import load_retargeted
from monocap.mocap.split import Split, split_of


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("clips", type=Path, help="folder of retargeted clips (tools/retarget_cmu.py)")
    ap.add_argument("--split", choices=[s.value for s in Split], default="test")
    ap.add_argument("--size", default="96x64")
    args = ap.parse_args(argv)
    runner = CliRunner()
    paths = [
        p
        for p in sorted(args.clips.glob("*_*.npz"))
        if split_of(p.stem.split("_")[0].zfill(3)) is Split(args.split)
    ]
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for path in paths:
            rc = load_retargeted(path)
            res = runner.invoke(
                app,
                [
                    "synth",
                    str(Path(tmp) / path.stem),
                    "--motion",
                    str(path),
                    "--frames",
                    str(rc.n_frames),
                    "--fps",
                    f"{rc.fps:g}",
                    "--size",
                    args.size,
                    "--noise",
                    "0",
                    "--force",
                ],
            )
            if res.exit_code != 0:
                failed += 1
                last = (res.output.strip().splitlines() or [repr(res.exception)])[-1]
                print(f"{path.stem}: exit {res.exit_code}: {last}")
    print(f"{len(paths) - failed} of {len(paths)} clips rendered, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
