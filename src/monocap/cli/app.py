"""The ``monocap`` typer application: one module per command or command group."""

from __future__ import annotations

import logging
from typing import Annotated

import typer

from monocap import __version__

app = typer.Typer(
    name="monocap",
    help="Monocular total motion capture: body, hands, feet and face from ordinary video.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"monocap {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    verbose: Annotated[
        int, typer.Option("--verbose", "-v", count=True, help="More log output (-vv: debug).")
    ] = 0,
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print version.")
    ] = False,
    debug: Annotated[
        bool,
        typer.Option("--debug", help="Show the traceback of an internal error (a bug)."),
    ] = False,
) -> None:
    """Monocular total motion capture: body, hands, feet and face from ordinary video."""
    from monocap.cli.errors import set_debug

    set_debug(debug)
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)


def _register() -> None:
    # Each command module attaches itself; imported here so `monocap --help` lists them all.
    from monocap.cli import detect, models, status
    from monocap.cli import eval as eval_cmd
    from monocap.cli import export as export_cmd
    from monocap.cli import fit as fit_cmd
    from monocap.cli import model as model_cmd
    from monocap.cli import plot as plot_cmd
    from monocap.cli import refine as refine_cmd
    from monocap.cli import render as render_cmd
    from monocap.cli import report as report_cmd
    from monocap.cli import run as run_cmd
    from monocap.cli import synth as synth_cmd

    # The order of `monocap --help`: the pipeline, its outputs, then the tools.
    for module in (
        run_cmd,
        detect,
        fit_cmd,
        refine_cmd,
        export_cmd,
        render_cmd,
        plot_cmd,
        report_cmd,
        status,
        synth_cmd,
        eval_cmd,
        models,
        model_cmd,
    ):
        module.register(app)


_register()


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
