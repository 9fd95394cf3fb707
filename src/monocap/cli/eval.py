"""``monocap eval WORK [--gt GT]``: score a capture against ground truth, or without it by
its own consistency (docs/eval.md)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.errors import handle_errors
from monocap.errors import BadGroundTruth


class StageChoice(str, Enum):
    fit = "fit"
    refine = "refine"


@handle_errors
def eval_command(
    work_dir: Annotated[
        Path,
        typer.Argument(
            help="Work directory with detect and fit/refine results.", show_default=False
        ),
    ],
    gt: Annotated[
        Path | None,
        typer.Option(
            "--gt",
            show_default=False,
            help="Ground truth: a `monocap synth` folder or gt.npz, a joints npz, or "
            "a COCO-WholeBody .json. Without it, every stage is scored by the figures "
            "that need no truth (WORK/eval-self.json).",
        ),
    ] = None,
    stage: Annotated[StageChoice, typer.Option(help="Which stage's results to score.")] = (
        StageChoice.fit
    ),
    out: Annotated[
        Path | None,
        typer.Option(
            help="Where to write the scores (default WORK/eval.json, "
            "WORK/eval-refine.json for --stage refine, WORK/eval-self.json without --gt).",
            show_default=False,
        ),
    ] = None,
    in_image: Annotated[
        bool,
        typer.Option(
            "--in-image-only",
            help="Score 3D points only where the true 2D point "
            "is inside the image (upper-body framings).",
        ),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Do not print the table.")] = False,
) -> None:
    """MPJPE and PA-MPJPE per body, hands, feet and face; 2D error and PCK; acceleration
    error and jitter; detection rates. Writes eval.json and prints a table. Without --gt:
    2D distance to the detections, acceleration, bone-length spread, foot skating, ground
    penetration and frame counts per stage (fit, refine, fit filtered)."""
    from monocap.evaluate.groundtruth import load_ground_truth
    from monocap.evaluate.predictions import load_predictions
    from monocap.evaluate.score import evaluate, markdown_table
    from monocap.io.npz import write_json_atomic
    from monocap.io.workdir import WorkDir

    WorkDir(work_dir).read_meta()  # a clear error when WORK is not a work directory
    if gt is None:
        _self_check(work_dir, out, quiet)
        return
    truth = load_ground_truth(gt)
    pred = load_predictions(work_dir, stage.value, truth.frames)
    if not (pred.has_stage.any() or pred.has_detect.any()):
        # Scores of nothing would all be null: say why instead (wrong file, or frames offset).
        f = truth.frames
        raise BadGroundTruth(
            f"{gt}: none of its {len(f)} frames ({int(f.min())}..{int(f.max())}) has a result "
            f"in {work_dir}; is it the ground truth of this capture?"
        )
    people = None
    if truth.source == "coco-wholebody":
        from monocap.evaluate.groundtruth import read_coco_people

        people = read_coco_people(gt)
    result = evaluate(truth, pred, in_image_only=in_image, people=people)
    name = "eval.json" if stage is StageChoice.fit else f"eval-{stage.value}.json"
    path = out if out is not None else work_dir / name
    write_json_atomic(path, {"schema_version": 1, **result.to_json(), "gt_path": str(gt)})
    if not quiet:
        typer.echo("\n".join(markdown_table(result)))
        typer.echo(f"scores -> {path}", err=True)


def _self_check(work_dir: Path, out: Path | None, quiet: bool) -> None:
    from monocap.evaluate.selfcheck_work import check_work, markdown_table
    from monocap.io.npz import write_json_atomic

    checks = check_work(work_dir)
    path = out if out is not None else work_dir / "eval-self.json"
    write_json_atomic(
        path,
        {
            "schema_version": 1,
            "kind": "monocap-eval-self",
            "stages": {k: c.to_json() for k, c in checks.items()},
        },
    )
    if not quiet:
        typer.echo("\n".join(markdown_table(checks)))
        typer.echo(f"figures -> {path}", err=True)


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_command)
