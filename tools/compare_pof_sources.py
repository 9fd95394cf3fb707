"""Fit ``monocap synth`` sequences with each ``--pof-source`` and score them against gt.npz.

Each FOLDER is a ``monocap synth`` output with the default detector's results in
``FOLDER/work`` (``monocap detect FOLDER/frames --out FOLDER/work --intrinsics
FOLDER/camera.json``). For every source (and lifter weight) the detections are linked into
``FOLDER/fit-<source>[-w<weight>]/`` and fitted there, then scored as ``monocap eval``
does (both through :mod:`monocap.pipeline`, the functions under those commands).
Prints a Markdown table of body MPJPE / PA-MPJPE (mm) per sequence and their means, and
writes it as JSON with ``--out``. Usage::

    python tools/compare_pof_sources.py build/seq/t1 build/seq/t2 ... [--weights 1,2] [--out F]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from acc_common import linked_work

from monocap import pipeline

SOURCES = ("mediapipe", "lifter", "both")


def prepare(folder: Path, name: str) -> Path:
    """A work directory sharing FOLDER/work's meta.json and detections, without fit results."""
    return linked_work(folder / "work", folder / name)


def run_one(folder: Path, source: str, weight: float) -> dict:
    tag = f"fit-{source}" + ("" if weight == 1.0 or source == "mediapipe" else f"-w{weight:g}")
    work = prepare(folder, tag)
    fitted = pipeline.fit(work, pipeline.FitOptions(pof_source=source, lifter_weight=weight))
    if fitted.all_failed:
        raise SystemExit(f"{work}: fit failed on every frame")
    scores = pipeline.evaluate(work, pipeline.EvalOptions(gt=folder)).scores
    body = scores["groups"]["body"]
    return {
        "sequence": folder.name,
        "config": tag[4:],
        "mpjpe_mm": round(body["mpjpe_mm"], 1),
        "pa_mpjpe_mm": round(body["pa_mpjpe_mm"], 1),
        "root_error_mm": round(body["root_error_mm"], 0),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--sources", default=",".join(SOURCES))
    ap.add_argument("--weights", default="1", help="lifter weights to try, comma-separated")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    for folder in args.folders:
        for source in args.sources.split(","):
            weights = (
                [1.0] if source == "mediapipe" else [float(w) for w in args.weights.split(",")]
            )
            for w in weights:
                rows.append(run_one(folder, source, w))
                print(json.dumps(rows[-1]), file=sys.stderr)
    configs = list(dict.fromkeys(r["config"] for r in rows))
    lines = ["| sequence | " + " | ".join(f"{c} MPJPE / PA" for c in configs) + " |"]
    lines.append("|---|" + "---|" * len(configs))
    for seq in dict.fromkeys(r["sequence"] for r in rows):
        cells = []
        for c in configs:
            r = next(r for r in rows if r["sequence"] == seq and r["config"] == c)
            cells.append(f"{r['mpjpe_mm']:.0f} / {r['pa_mpjpe_mm']:.0f}")
        lines.append(f"| {seq} | " + " | ".join(cells) + " |")
    means = []
    for c in configs:
        rs = [r for r in rows if r["config"] == c]
        m = sum(r["mpjpe_mm"] for r in rs) / len(rs)
        pa = sum(r["pa_mpjpe_mm"] for r in rs) / len(rs)
        means.append(f"**{m:.0f} / {pa:.0f}**")
    lines.append("| mean | " + " | ".join(means) + " |")
    print("\n".join(lines))
    if args.out is not None:
        args.out.write_text(json.dumps({"rows": rows, "table": lines}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
