"""``monocap export WORK --to FILE``: animation and data files from a stage's results."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import ModelDirOpt, ModelOpt, WorkArg
from monocap.cli.errors import handle_errors

FramesOpt = Annotated[
    str | None,
    typer.Option(
        "--frames",
        help="Source frames A:B (B exclusive; A: or :B leave an end open).",
        show_default=False,
    ),
]


class StageChoice(str, Enum):
    refine = "refine"
    fit = "fit"


PersonOpt = Annotated[
    int | None,
    typer.Option(
        "--person",
        min=0,
        help="With several people (detect --max-people): only this track id (default: "
        "everyone; .glb one character each, other formats a file per person, NAME_personID).",
        show_default=False,
    ),
]


class UpChoice(str, Enum):
    y = "y"
    z = "z"


StageOpt = Annotated[
    StageChoice | None,
    typer.Option(
        help="Which results to read (default: refine if present, else fit).", show_default=False
    ),
]


@handle_errors
def export(
    work_dir: WorkArg,
    to: Annotated[
        Path,
        typer.Option(
            "--to",
            help="Output file; the extension picks the format: .glb .fbx (needs "
            "monocap[blender]) .bvh .obj .ply (a folder of per-frame meshes) .csv .json .npz.",
            show_default=False,
        ),
    ],
    stage: StageOpt = None,
    frames: FramesOpt = None,
    fps: Annotated[
        float | None,
        typer.Option(
            help="Frame rate to write (default: the work directory's).", show_default=False
        ),
    ] = None,
    max_influences: Annotated[
        int | None,
        typer.Option(
            help=".glb/.fbx: at most N skinning influences per vertex; default all (and, in "
            ".glb, helper joints that make the first JOINTS set alone a good four-influence "
            "skinning). .glb: the best N of each vertex's joints, fitted to reproduce the full "
            "skinning, no helper joints. .fbx: N >= 4 gives four through helper joints (extra "
            "bones, for Unity at 4 bones), N < 4 the best N joints.",
            show_default=False,
        ),
    ] = None,
    helpers: Annotated[
        bool,
        typer.Option(
            help=".glb: helper joints (baked per frame) so that readers of one JOINTS set "
            "(three.js) skin within millimetres; --no-helpers for the model's skeleton only "
            "(to put other motion on the mesh).",
        ),
    ] = True,
    up: Annotated[
        UpChoice | None,
        typer.Option(
            help=".obj/.ply: the meshes' up axis (default: y for .obj, z for .ply, what "
            "Blender's importers assume).",
            show_default=False,
        ),
    ] = None,
    timecode_start: Annotated[
        str | None,
        typer.Option(
            help=".csv: time of day of the first frame, HH:MM:SS[.sss] (default 00:00:00); "
            "Live Link Face timecodes count from it at 60 frames per second.",
            show_default=False,
        ),
    ] = None,
    person: PersonOpt = None,
    model: ModelOpt = "default",
    model_dir: ModelDirOpt = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No summary line.")] = False,
) -> None:
    """Export WORK's motion: glTF/FBX (skinned mesh, morphs, animation), BVH, meshes, CSV, JSON.

    Frames without a result are skipped and listed as gaps (BVH interpolates them, since it
    has one fixed frame time). docs/export.md describes every format.
    """
    from monocap.body import load_body_model
    from monocap.export.sequence import parse_frame_range
    from monocap.export.target import export_work, format_of

    format_of(to)  # an unknown extension fails before the model loads
    rng = parse_frame_range(frames)
    body = load_body_model(model, model_dir)
    result = export_work(
        work_dir,
        to,
        body,
        None if stage is None else stage.value,
        rng,
        fps,
        max_influences,
        None if up is None else up.value,
        timecode_start,
        helpers,
        person,
    )
    if not quiet:
        typer.echo(result.summary(), err=True)


def register(app: typer.Typer) -> None:
    app.command("export")(export)
