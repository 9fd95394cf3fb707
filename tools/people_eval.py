"""Per-person 2D scores of a capture of several people against COCO-WholeBody labels.

Usage::

    python tools/people_eval.py WORK LABELS.json [MORE_LABELS.json ...] [--stage fit|refine]
                                [--min-iou 0.3] [--json OUT.json]

The labels are COCO-WholeBody people on any frames of the capture (image i is frame i, in
natural order of ``file_name``: a photo's one image, or one image per video frame as
``tools/people_labels.py`` writes them). An annotation's ``person`` (optional) says which
person of the scene it shows; without it each annotation is a person of its own. Several
files are one set of labels (:func:`merge_labels`: a view's triangulated labels and its
people labelled by hand), so on a frame every labelled person is paired at once.

Every person the capture holds is scored: those fit fitted (``fit/shape_<ID>.npz``; person
0 of a one-person capture), or, before fit, every track of the detect records. On each
labelled frame the annotations and the captured people are paired one to one by box IoU
(at least ``--min-iou``; otherwise the annotation is **not captured**) and each pair is
scored on the body (``monocap.evaluate.people_scores``): PCK within 0.1 of the
annotation's body box, the stage's keypoints and detect's. Prints one line per labelled
person: annotations captured, the tracks that captured them, body PCK@0.1 (stage and
detect), the worst annotation's PCK and the median body 2D error in pixels.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

from monocap.detect.people import persons
from monocap.errors import MonocapError
from monocap.evaluate.groundtruth import K_STANDARD, People, read_coco_people
from monocap.evaluate.people_scores import annotation_scores, person_scores
from monocap.evaluate.predictions import load_predictions
from monocap.io.workdir import WorkDir
from monocap.pipeline.people import fitted_people


def captured_people(work: Path, frames: list[int]) -> list[int]:
    """The fitted track ids, else every track id of the labelled frames' detect records."""
    fitted = fitted_people(work)
    if fitted is not None:
        return fitted
    wd = WorkDir(work)
    ids: set[int] = set()
    for f in frames:
        rec = wd.read_current("detect", f)
        if rec is not None:
            ids.update(pid for pid, _ in persons(rec))
    return sorted(ids) or [0]


# Annotation ids of the k-th labels file (from 0) are offset by k times this when merged.
ID_STRIDE = 1_000_000
NOBODY = People(
    np.zeros(0, np.int64),
    np.zeros((0, K_STANDARD, 2)),
    np.zeros((0, K_STANDARD)),
    np.zeros((0, 4)),
)


def merge_labels(files: list[Path]) -> tuple[list[People], dict[int, int]]:
    """The annotated people of several COCO files, frame by frame (image i of every file is
    frame i; the longest file's frames), and ``{annotation id: scene person}``; the k-th
    file's annotation ids offset by ``k * ID_STRIDE`` so that they stay apart."""
    docs = [(read_coco_people(f), json.loads(f.read_text())) for f in files]
    n = max(len(people) for people, _ in docs)
    merged: list[People] = []
    for f in range(n):
        rows = [
            (people[f], k * ID_STRIDE)
            for k, (people, _) in enumerate(docs)
            if f < len(people) and len(people[f].ids)
        ]
        if not rows:
            merged.append(NOBODY)
            continue
        merged.append(
            People(
                np.concatenate([p.ids + off for p, off in rows]),
                np.concatenate([p.points for p, _ in rows]),
                np.concatenate([p.flags for p, _ in rows]),
                np.concatenate([p.boxes for p, _ in rows]),
            )
        )
    label_of = {
        int(a["id"]) + k * ID_STRIDE: int(a["person"])
        for k, (_, doc) in enumerate(docs)
        for a in doc["annotations"]
        if "person" in a
    }
    return merged, label_of


def score(work: Path, labels: list[Path], stage: str, min_iou: float) -> tuple[list, list]:
    """Annotation scores and the labelled people's pooled scores."""
    people, label_of = merge_labels(labels)
    frames = np.arange(len(people))
    labelled = [f for f, p in enumerate(people) if len(p.ids)]
    preds = {
        pid: load_predictions(work, stage, frames, pid) for pid in captured_people(work, labelled)
    }
    anns = annotation_scores(people, preds, label_of, min_iou)
    return anns, person_scores(anns)


def _pct(v: float) -> str:
    return "n/a" if not np.isfinite(v) else f"{100 * v:.1f} %"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("work", type=Path)
    ap.add_argument("labels", type=Path, nargs="+", help="COCO files, merged frame by frame")
    ap.add_argument("--stage", choices=("fit", "refine"), default="fit")
    ap.add_argument("--min-iou", type=float, default=0.3)
    ap.add_argument("--json", type=Path, default=None, help="also write the scores here")
    a = ap.parse_args(argv)
    try:
        anns, pooled = score(a.work, a.labels, a.stage, a.min_iou)
    except (MonocapError, OSError, ValueError, KeyError, TypeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    names = " + ".join(p.name for p in a.labels)
    print(f"{a.work} ({a.stage}) vs {names}: {len(anns)} annotations")
    for p in pooled:
        print(
            f"  person {p.label}: captured {p.captured}/{p.annotations} by tracks "
            f"{list(p.people)}, body PCK@0.1 {_pct(p.pck)} (detect {_pct(p.detect_pck)}), "
            f"worst {_pct(p.worst_pck)}, median body 2D "
            + ("n/a" if not np.isfinite(p.median_px) else f"{p.median_px:.1f} px")
        )
    if a.json is not None:
        rows = [{**asdict(s), "errors_px": list(s.errors_px)} for s in anns]
        out = {"annotations": rows, "people": [asdict(p) for p in pooled]}
        a.json.write_text(json.dumps(out, indent=1, allow_nan=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
