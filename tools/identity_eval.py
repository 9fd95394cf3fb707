"""ID switches and fragmentation of a work directory's detect tracks against hand labels.

Usage::

    python tools/identity_eval.py WORK LABELS.json [--min-iou 0.3] [--json OUT.json]

``LABELS.json`` is a ``monocap-identity-labels`` file (tests/data/identity/, docs/multi.md).
Each current ``WORK/detect`` record gives its people (one person, track 0, without
``--max-people``; every tracked person with it) as the box of their confident BlazePose
landmarks; ``monocap.track.identity.score`` matches them to the labelled boxes and counts
ID switches, fragmentations and track jumps. Prints one line per labelled person, then the
tracks of every frame that are no labelled person (``monocap.track.identity.
unlabelled_tracks``: never overlapping a labelled box of the nearest labelled frame): false
tracks, with how many frames each lasts.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from monocap.detect.people import person_box, persons
from monocap.errors import MonocapError
from monocap.io.workdir import WorkDir
from monocap.track.identity import load_labels, score, unlabelled_tracks

FIELDS = ("presence", "body_landmarks", "body_landmarks_conf", "person_ids")


def read_tracks(work: Path, frames: list[int]) -> dict[int, dict]:
    """``{frame: {track id: box}}`` of the current detect records of ``frames``."""
    wd = WorkDir(work)
    out = {}
    for f in frames:
        rec = wd.read_current("detect", f)
        if rec is None:
            continue
        boxes = {pid: person_box(p) for pid, p in persons(rec)}
        out[f] = {pid: b for pid, b in boxes.items() if b is not None}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("work", type=Path)
    ap.add_argument("labels", type=Path)
    ap.add_argument("--min-iou", type=float, default=0.3)
    ap.add_argument("--json", type=Path, default=None, help="also write the scores here")
    a = ap.parse_args(argv)
    try:
        labels = load_labels(a.labels)
        every = read_tracks(a.work, WorkDir(a.work).frame_indices("detect"))
    except MonocapError as err:
        print(f"error: {err}", file=sys.stderr)
        return err.exit_code
    tracks = {f: t for f, t in every.items() if f in labels.boxes}
    result = score(labels, tracks, a.min_iou)
    false = unlabelled_tracks(labels, every, a.min_iou)
    rows = {}
    print(
        f"{a.work} vs {a.labels.name} ({len(labels.boxes)} labelled frames, "
        f"{len(tracks)} with detect records)"
    )
    for p in sorted(result.people):
        s = result.people[p]
        main_ = "main" if p in labels.main else "other"
        print(
            f"  person {p} ({main_}): matched {s.matched}/{s.labelled}, ID switches "
            f"{s.switches}, fragmentations {s.fragments}, tracks {s.tracks}"
        )
        rows[p] = {"main": p in labels.main, **vars(s)}
    print(f"  track jumps (a track passing to another person): {result.jumps}")
    print(
        f"  tracks that are no labelled person: {len(false)}"
        + "".join(f"\n    track {u.track}: {u.frames} frames from {u.first}" for u in false)
    )
    if a.json is not None:
        out = {"people": rows, "jumps": result.jumps, "unlabelled": [vars(u) for u in false]}
        a.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
