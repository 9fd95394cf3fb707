"""Per-person 2D scores of a capture of several people against COCO-WholeBody labels.

Usage::

    python tools/people_eval.py WORK LABELS.json [--stage fit|refine] [--json OUT.json]

Every person the work directory's fit fitted (its ``fit/shape_<ID>.npz`` files; person 0
for a one-person capture) is scored with ``monocap eval --gt LABELS.json --person ID``
(``WORK/eval-person<ID>.json``): each person is matched, frame by frame, to the annotation
whose box overlaps its own most (``monocap.evaluate.matching``). Then every annotated person
is given the captured person that overlaps it most (box IoU at least ``--min-iou``, 0.3):
an annotation with none is **not captured**. Prints one line per annotation: the person
captured, the overlap, body PCK@0.1 and the body's median 2D error in pixels. The labelled
files are single frames (a photo, or one frame of a clip), so a track is one annotation.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from monocap.errors import MonocapError
from monocap.pipeline import EvalOptions, evaluate
from monocap.pipeline.people import fitted_people


def person_scores(work: Path, labels: Path, stage: str) -> dict[int, dict]:
    """``{track id: eval scores}`` of every fitted person of ``work``."""
    people = fitted_people(work) or [0]
    out = {}
    for pid in people:
        try:
            done = evaluate(work, EvalOptions(gt=labels, stage=stage, person=pid))
        except MonocapError as err:  # a track outside the labelled frames
            print(f"  person {pid}: not scored ({err})", file=sys.stderr)
            continue
        out[pid] = done.scores
    return out


def per_annotation(scores: dict[int, dict], min_iou: float) -> dict[int, dict]:
    """``{annotation id: {person, iou, pck, error_2d_px}}``: the person overlapping each
    annotation most (person None: no person overlaps it by ``min_iou``)."""
    best: dict[int, dict] = {}
    for pid, s in scores.items():
        for m in s.get("person_match") or ():
            aid, iou = m.get("annotation_id"), m.get("iou")
            if aid is None or iou is None or iou < min_iou:
                continue
            if aid not in best or iou > best[aid]["iou"]:
                body = s["groups"]["body"]
                best[aid] = {
                    "person": pid,
                    "iou": iou,
                    "pck": body.get("pck"),
                    "error_2d_px": body.get("error_2d_px"),
                }
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("work", type=Path)
    ap.add_argument("labels", type=Path)
    ap.add_argument("--stage", choices=("fit", "refine"), default="fit")
    ap.add_argument("--min-iou", type=float, default=0.3)
    ap.add_argument("--json", type=Path, default=None, help="also write the scores here")
    a = ap.parse_args(argv)
    try:
        doc = json.loads(a.labels.read_text())
        annotations = [int(x["id"]) for x in doc["annotations"]]
        scores = person_scores(a.work, a.labels, a.stage)
    except (MonocapError, OSError, ValueError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    best = per_annotation(scores, a.min_iou)
    print(f"{a.work} ({a.stage}) vs {a.labels.name}: {len(annotations)} annotated people")
    for aid in annotations:
        b = best.get(aid)
        if b is None:
            print(f"  annotation {aid}: not captured")
            continue
        pck = "n/a" if b["pck"] is None else f"{100 * b['pck']:.1f} %"
        err = "n/a" if b["error_2d_px"] is None else f"{b['error_2d_px']:.1f} px"
        print(
            f"  annotation {aid}: person {b['person']} (box IoU {b['iou']:.2f}), "
            f"body PCK@0.1 {pck}, body 2D {err}"
        )
    if a.json is not None:
        a.json.write_text(json.dumps({"annotations": annotations, "captured": best}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
