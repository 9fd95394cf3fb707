"""``monocap run SOURCE --out WORK``: detect, fit and refine in one resumable command."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.common import (
    EndOpt,
    FocalOpt,
    ForceOpt,
    FpsOpt,
    IntrinsicsOpt,
    ModelsDirOpt,
    OutOpt,
    QuietOpt,
    SourceArg,
    StartOpt,
    StepOpt,
)
from monocap.cli.errors import handle_errors


@handle_errors
def run(
    source: SourceArg,
    out: OutOpt = Path("monocap-out"),
    start: StartOpt = 0,
    end: EndOpt = None,
    step: StepOpt = 1,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    focal: FocalOpt = None,
    intrinsics: IntrinsicsOpt = None,
    fps: FpsOpt = None,
    models_dir: ModelsDirOpt = None,
    refine: Annotated[
        bool, typer.Option("--refine/--no-refine", help="Run the refine stage too.")
    ] = True,
    chunk: Annotated[int, typer.Option(help="refine --chunk (0: one chunk).")] = 0,
) -> None:
    """Run detect, fit and refine on SOURCE into WORK; a rerun continues where it stopped.

    For clusters, run the stages one by one with --shard (docs/cli.md): fit estimates one
    shape from the whole sequence's detections, so it waits for every detect shard.
    """
    from monocap.cli.detect import detect
    from monocap.cli.fit import fit
    from monocap.cli.refine import refine as refine_stage
    from monocap.cli.status import stage_status
    from monocap.io.workdir import WorkDir

    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    detect(
        source,
        out,
        start=start,
        end=end,
        step=step,
        force=force,
        quiet=quiet,
        focal=focal,
        intrinsics=intrinsics,
        fps=fps,
        models_dir=models_dir,
    )
    seconds["detect"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    fit(out, force=force, quiet=quiet)
    seconds["fit"] = time.perf_counter() - t0
    if refine:
        t0 = time.perf_counter()
        refine_stage(out, force=force, quiet=quiet, chunk=chunk)
        seconds["refine"] = time.perf_counter() - t0
    if quiet:
        return
    work = WorkDir(out)
    selected = work.read_meta().selected()
    typer.echo(f"\nmonocap run: {len(selected)} frames of {source}", err=True)
    for stage, secs in seconds.items():
        st = stage_status(work, stage, selected)
        rate = f"{st.done / secs:.1f} frames/s" if secs > 0 and st.done else "-"
        typer.echo(
            f"  {stage:<7} {st.done:>6} done {st.failed:>5} failed {st.missing:>5} "
            f"missing  {secs:8.1f} s  {rate}",
            err=True,
        )
    last = "refine" if refine else "fit"
    typer.echo(
        f"  results: {work.stage_dir(last)}  (export: monocap export {out} --to "
        f"capture.glb; look: monocap report {out})",
        err=True,
    )


def register(app: typer.Typer) -> None:
    app.command("run")(run)
