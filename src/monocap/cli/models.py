"""``monocap models fetch|list|info``: the default networks' store."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from monocap.cli.errors import handle_errors
from monocap.errors import BadModelFile, ModelsMissing

models_app = typer.Typer(
    name="models",
    help="Fetch, list and describe the default networks (MediaPipe, converted to ONNX).",
    no_args_is_help=True,
)

ModelsDirOpt = Annotated[
    Path | None,
    typer.Option(
        "--models-dir",
        help="Models folder (default: $MONOCAP_MODELS or ~/.cache/monocap/models).",
        show_default=False,
        file_okay=False,
    ),
]


@models_app.command("fetch")
@handle_errors
def fetch(
    source: Annotated[
        Path | None,
        typer.Option(
            "--from",
            help="Use this mediapipe wheel, or a folder with it or with the .tflite files, "
            "instead of downloading (offline clusters).",
            show_default=False,
        ),
    ] = None,
    models_dir: ModelsDirOpt = None,
    verify: Annotated[
        bool,
        typer.Option(help="Compare each conversion with its original (needs ai-edge-litert)."),
    ] = True,
    force: Annotated[bool, typer.Option("--force", help="Convert again even if up to date.")] = (
        False
    ),
) -> None:
    """Download (or take --from) the MediaPipe wheel, check, convert and store the networks.

    Does nothing when the folder already holds every network intact.
    """
    from monocap.nets.fetch import fetch_models

    result = fetch_models(models_dir, source, verify=verify, force=force)
    if not result.converted:
        typer.echo(f"models in {result.models_dir} are up to date")
        return
    typer.echo(f"stored {len(result.converted)} networks in {result.models_dir}")
    for report in result.checks:
        typer.echo(f"  verified {report.summary()}")
    if verify and not result.checks:
        typer.echo("  (not verified: install ai-edge-litert to compare with the originals)")


def _fmt_shape(shape: tuple[int, ...]) -> str:
    return "x".join(str(d) for d in shape)


@models_app.command("list")
@handle_errors
def list_models(models_dir: ModelsDirOpt = None) -> None:
    """List the stored networks with their input and whether their file is intact."""
    from monocap.nets.store import FETCH_HINT, entry_problem, read_manifest, resolve_models_dir

    folder = resolve_models_dir(models_dir)
    manifest = read_manifest(folder)
    if manifest is None:
        raise ModelsMissing(f"no models in {folder}; {FETCH_HINT}")
    typer.echo(f"{folder} (converter {manifest.converter})")
    typer.echo(f"{'name':<28}{'input':<16}{'range':<12}{'status'}")
    missing = corrupt = 0
    for entry in manifest.models:
        x = entry.inputs[0]
        lo, hi = x.value_range or (0.0, 1.0)
        problem = entry_problem(folder, entry)
        if problem is not None:
            gone = not (folder / entry.file).is_file()
            missing, corrupt = missing + gone, corrupt + (not gone)
        status = "ok" if problem is None else "BROKEN: " + problem
        typer.echo(f"{entry.name:<28}{_fmt_shape(x.shape):<16}{f'[{lo:g},{hi:g}]':<12}{status}")
    # docs/cli.md: 10 for a corrupt file, 9 when files are only missing.
    if corrupt:
        raise BadModelFile(
            f"{corrupt} model file(s) corrupt, {missing} missing; rerun `monocap models fetch`"
        )
    if missing:
        raise ModelsMissing(f"{missing} model file(s) missing; rerun `monocap models fetch`")


@models_app.command("info")
@handle_errors
def info(
    name: Annotated[str, typer.Argument(help="Network name, as `monocap models list` shows.")],
    models_dir: ModelsDirOpt = None,
) -> None:
    """Describe one stored network: source, checksums, inputs, outputs, licence, check."""
    from monocap.nets.store import entry_problem, model_entry

    folder, e = model_entry(name, models_dir)
    problem = entry_problem(folder, e)
    lines = [
        f"name:      {e.name}",
        f"summary:   {e.summary}",
        f"file:      {folder / e.file} ({'ok' if problem is None else problem})",
        f"onnx sha256:   {e.onnx_sha256}",
        f"source:    {e.source}",
        f"source sha256: {e.source_sha256}",
        f"origin:    {e.origin}",
        f"licence:   {e.licence}",
        f"verified:  {e.verified}",
        "inputs:",
    ]
    for t in e.inputs:
        lo, hi = t.value_range or (0.0, 1.0)
        lines.append(
            f"  {t.name}: {_fmt_shape(t.shape)} {t.dtype} {t.layout}, values in [{lo:g}, {hi:g}]"
        )
    lines.append("outputs:")
    lines += [f"  {t.name}: {_fmt_shape(t.shape)} {t.dtype} {t.layout}".rstrip() for t in e.outputs]
    typer.echo("\n".join(lines))


def register(app: typer.Typer) -> None:
    app.add_typer(models_app, name="models")
