"""A test-only stage and CLI command that exercise the driver (the shipped CLI has none).

Each frame's output is the frame's mean BGR colour plus a running sum over the run's
previous frames, so results depend on ``previous`` the way a tracker or warm start does.
Run as a script: ``python tests/toy_stage.py SOURCE --out WORK [--sleep S] [--shard K/N]``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from monocap.cli import common
from monocap.cli.errors import handle_errors
from monocap.errors import FrameError


class ToyStage:
    name = "toy"
    version = 1
    needs_frames = True

    def __init__(self, gain: float = 1.0, sleep: float = 0.0, fail_dark: bool = False) -> None:
        self.gain = gain
        self.sleep = sleep
        self.fail_dark = fail_dark

    def settings(self) -> dict:
        return {"gain": self.gain}

    def input_fingerprint(self, ctx, index: int) -> str:
        return ""

    def process(self, ctx, index, image, previous):
        if self.sleep:
            time.sleep(self.sleep)
        mean = image.reshape(-1, 3).mean(axis=0) * self.gain
        if self.fail_dark and mean.sum() < 1:
            raise FrameError("frame is black")
        running = mean + (previous["running"] if previous is not None else 0.0)
        return {
            "mean": mean.astype(np.float64),
            "running": running,
            "warm": np.array(previous is not None),
        }


def make_app() -> typer.Typer:
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)

    @app.command()
    @handle_errors
    def toy(
        source: common.SourceArg,
        out: common.OutOpt = Path("monocap-out"),
        start: common.StartOpt = 0,
        end: common.EndOpt = None,
        step: common.StepOpt = 1,
        shard: common.ShardOpt = None,
        focal: common.FocalOpt = None,
        intrinsics: common.IntrinsicsOpt = None,
        force: common.ForceOpt = False,
        quiet: common.QuietOpt = False,
        gain: Annotated[float, typer.Option()] = 1.0,
        sleep: Annotated[float, typer.Option()] = 0.0,
    ) -> None:
        """Toy stage."""
        ctx = common.context_for_source(
            source, out, start, end, step, focal, intrinsics, force=force
        )
        common.run_and_summarise(ToyStage(gain, sleep, fail_dark=True), ctx, shard, force, quiet)

    @app.command()
    def other() -> None:
        """Keep typer in multi-command mode."""

    return app


if __name__ == "__main__":
    make_app()()
