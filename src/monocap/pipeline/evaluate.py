"""``evaluate(work, EvalOptions(...))``: score a capture, as ``monocap eval`` does.

With ground truth (``gt``: a ``monocap synth`` folder or gt.npz, a joints npz, or a
COCO-WholeBody .json) one stage's results are scored into ``WORK/eval.json``
(``WORK/eval-refine.json`` for ``stage=refine``); without it every stage gets the figures
that need no truth, in ``WORK/eval-self.json``. Fields: docs/eval.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from monocap.errors import BadGroundTruth, UsageError

EVAL_VERSION = 1


class EvalStage(str, Enum):
    """Which stage's results are scored against ground truth."""

    fit = "fit"
    refine = "refine"


@dataclass(frozen=True)
class EvalOptions:
    """Every option of ``monocap eval`` but ``--quiet``, one field each, same name.

    ``out``: where the scores go (default as in the module docstring); ``in_image_only``:
    3D points scored only where the true 2D point is inside the image (upper-body framings).
    """

    gt: Path | None = None
    stage: EvalStage = EvalStage.fit
    out: Path | None = None
    in_image_only: bool = False
    # Several people (docs/multi.md): score this track id (default name eval-person<ID>.json).
    person: int | None = None

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "stage", EvalStage(self.stage))
        except ValueError as err:
            raise UsageError(f"--stage must be fit or refine, not {self.stage!r}") from err


@dataclass(frozen=True)
class EvalSummary:
    """What :func:`evaluate` wrote: ``path``, ``scores`` (its JSON object as read back
    from it: sorted keys, lists, NaN as in the file), and ``table``, the Markdown lines
    ``monocap eval`` prints."""

    path: Path
    scores: dict[str, Any]
    table: list[str]


def evaluate(work: str | Path, options: EvalOptions | None = None) -> EvalSummary:
    """Score ``work`` (module docstring). Raises :class:`monocap.errors.BadGroundTruth`
    when the truth is unreadable or covers none of the captured frames, and other
    :class:`monocap.errors.MonocapError` when ``work`` is not a work directory."""
    from monocap.evaluate.groundtruth import load_ground_truth
    from monocap.evaluate.predictions import load_predictions
    from monocap.evaluate.score import evaluate as score
    from monocap.evaluate.score import markdown_table
    from monocap.io.npz import write_json_atomic
    from monocap.io.workdir import WorkDir

    o = options or EvalOptions()
    work = Path(work)
    WorkDir(work).read_meta()  # a clear error when WORK is not a work directory
    if o.gt is None:
        return _self_check(work, o.out)
    truth = load_ground_truth(o.gt)
    pred = load_predictions(work, o.stage.value, truth.frames, o.person)
    if not (pred.has_stage.any() or pred.has_detect.any()):
        # Scores of nothing would all be null: say why instead (wrong file, or frames offset).
        f = truth.frames
        raise BadGroundTruth(
            f"{o.gt}: none of its {len(f)} frames ({int(f.min())}..{int(f.max())}) has a "
            f"result in {work}; is it the ground truth of this capture?"
        )
    people = None
    if truth.source == "coco-wholebody":
        from monocap.evaluate.groundtruth import read_coco_people

        people = read_coco_people(o.gt)
    result = score(truth, pred, in_image_only=o.in_image_only, people=people)
    name = "eval" if o.stage is EvalStage.fit else f"eval-{o.stage.value}"
    name += ("" if o.person is None else f"-person{o.person}") + ".json"
    path = o.out if o.out is not None else work / name
    scores = {"schema_version": EVAL_VERSION, **result.to_json(), "gt_path": str(o.gt)}
    if o.person is not None:
        scores["person"] = o.person
    write_json_atomic(path, scores)
    return EvalSummary(path, json.loads(path.read_text()), markdown_table(result))


def _self_check(work: Path, out: Path | None) -> EvalSummary:
    from monocap.evaluate.selfcheck_work import check_work, markdown_table
    from monocap.io.npz import write_json_atomic

    checks = check_work(work)
    path = out if out is not None else work / "eval-self.json"
    scores = {
        "schema_version": EVAL_VERSION,
        "kind": "monocap-eval-self",
        "stages": {k: c.to_json() for k, c in checks.items()},
    }
    write_json_atomic(path, scores)
    return EvalSummary(path, json.loads(path.read_text()), markdown_table(checks))
