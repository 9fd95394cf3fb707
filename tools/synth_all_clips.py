"""Check that ``monocap synth --motion CLIP.npz`` renders every clip of a CMU split.

Usage::

    python tools/retarget_cmu.py DATA --out build/cmu-retarget-step24 --split test --step 24
    python tools/synth_all_clips.py build/cmu-retarget-step24 --split test

Each retargeted clip is rendered whole (every stored frame once, at the clip's own rate) at
a small size with the default ``--travel keep``, so a root that walks out of the image is
exercised; :func:`monocap.pipeline.synth` (what the command calls) runs in this process.
Prints one line per clip that failed (the exit code the command would give, and the
error's message) and a count; exits 1 if any failed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from monocap import pipeline
from monocap.errors import MonocapError
from monocap.mocap.clipfile import load_retargeted
from monocap.mocap.split import Split, split_of


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("clips", type=Path, help="folder of retargeted clips (tools/retarget_cmu.py)")
    ap.add_argument("--split", choices=[s.value for s in Split], default="test")
    ap.add_argument("--size", default="96x64")
    args = ap.parse_args(argv)
    paths = [
        p
        for p in sorted(args.clips.glob("*_*.npz"))
        if split_of(p.stem.split("_")[0].zfill(3)) is Split(args.split)
    ]
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for path in paths:
            rc = load_retargeted(path)
            options = pipeline.SynthOptions(
                motion=str(path), frames=rc.n_frames, fps=rc.fps, size=args.size, noise=0.0
            )
            try:
                pipeline.synth(Path(tmp) / path.stem, options, force=True)
            except MonocapError as err:
                failed += 1
                print(f"{path.stem}: exit {err.exit_code}: {err}")
    print(f"{len(paths) - failed} of {len(paths)} clips rendered, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
