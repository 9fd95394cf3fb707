"""The library API (monocap.pipeline) against the CLI: same options, byte-identical files."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from monocap import pipeline
from monocap.cli import detect as detect_cli
from monocap.cli import eval as eval_cli
from monocap.cli import fit as fit_cli
from monocap.cli import refine as refine_cli
from monocap.cli import synth as synth_cli
from monocap.cli.app import app
from monocap.errors import UsageError
from monocap.pipeline.run import NO_SHARD

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "astronaut.png"
# `run` takes every stage option but these, which it refuses saying why (docs/cli.md):
# --shard, since fit estimates one shape from all detections and the lifter reads
# neighbouring frames, so a cluster runs the stages one by one.
NOT_IN_RUN = {"shard"}


def _params(name: str) -> dict[str, dict]:
    command = typer.main.get_command(app).commands[name]
    return {
        p.name: {
            "opts": p.opts,
            "secondary": p.secondary_opts,
            "help": getattr(p, "help", None),
            "default": p.default,
            "type": p.type_descriptor.annotation,
            "show_default": p.show_default,
            "required": p.required,
            "kind": p.param_type_name,
        }
        for p in command.params
    }


@pytest.mark.parametrize("stage", ["detect", "fit", "refine"])
def test_run_takes_every_option_of_each_stage(stage):
    run, theirs = _params("run"), _params(stage)
    options = {n: p for n, p in theirs.items() if p["kind"] == "option" and n not in NOT_IN_RUN}
    missing = sorted(set(options) - set(run))
    assert not missing, f"monocap run lacks {stage}'s options {missing}"
    for name, p in options.items():
        assert run[name] == p, f"--{name} differs between run and {stage}"
    shown = CliRunner().invoke(app, ["run", "--help"], terminal_width=200).output
    assert all(opt in shown for p in options.values() for opt in p["opts"])


def test_run_refuses_shard_with_its_reason(tmp_path):
    run = _params("run")
    assert set(NOT_IN_RUN) <= set(run)  # declared, so that it can say why
    hidden = {p.name for p in typer.main.get_command(app).commands["run"].params if p.hidden}
    assert hidden == NOT_IN_RUN
    shown = CliRunner().invoke(app, ["run", "--help"], terminal_width=200).output
    options = shown.split("Options", 1)[1]  # the table, below the command's description
    assert "--jobs" in options and "--shard" not in options
    res = CliRunner().invoke(
        app, ["run", str(tmp_path), "--out", str(tmp_path / "w"), "--shard", "1/2"]
    )
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert lines == [f"monocap: error: {NO_SHARD}"] and "one shape" in NO_SHARD
    assert not (tmp_path / "w").exists()  # refused before anything is written


@pytest.mark.parametrize(
    ("builder", "options"),
    [
        (detect_cli.detect_options, pipeline.DetectOptions),
        (fit_cli.fit_options, pipeline.FitOptions),
        (refine_cli.refine_options, pipeline.RefineOptions),
        (synth_cli.synth_options, pipeline.SynthOptions),
        (eval_cli.eval_options, pipeline.EvalOptions),
    ],
)
def test_one_cli_option_per_settings_field(builder, options):
    params = inspect.signature(builder).parameters
    fields = {f.name: f.default for f in dataclasses.fields(options)}
    assert list(params) == list(fields)
    assert {n: p.default for n, p in params.items()} == fields
    assert builder() == options()


def test_options_are_checked_where_declared():
    with pytest.raises(UsageError, match="--step"):
        pipeline.DetectOptions(step=0)
    with pytest.raises(UsageError, match="go together"):
        pipeline.DetectOptions(body_net=Path("x.onnx"))
    with pytest.raises(UsageError, match="projection"):
        pipeline.FitOptions(projection="orthographic")
    assert pipeline.FitOptions(projection="weak").projection is pipeline.Projection.weak
    with pytest.raises(UsageError, match="--overlap"):
        pipeline.RefineOptions(chunk=2, overlap=2)


def _frames(folder: Path) -> Path:
    """Three frames: the example photo, shifted a few pixels each frame."""
    folder.mkdir()
    img = cv2.imread(str(EXAMPLE))
    for i in range(3):
        cv2.imwrite(str(folder / f"{i:02d}.png"), np.roll(img, 4 * i, axis=1))
    return folder


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_api_writes_the_same_bytes_as_the_cli(tmp_path, default_models):
    source = _frames(tmp_path / "frames")
    cli_work, api_work = tmp_path / "cli", tmp_path / "api"
    args = ["--focal", "700", "--shape-frames", "2", "--chunk", "2", "--overlap", "1"]
    res = CliRunner().invoke(app, ["run", str(source), "--out", str(cli_work), "--quiet", *args])
    assert res.exit_code == 0, res.output
    summary = pipeline.run(
        source,
        api_work,
        pipeline.DetectOptions(focal=700.0),
        pipeline.FitOptions(shape_frames=2),
        pipeline.RefineOptions(chunk=2, overlap=1),
    )
    assert [s.stage for s in summary.stages] == ["detect", "fit", "refine"]
    assert all(s.computed == 3 and not s.failed for s in summary.stages)
    assert summary.results == api_work / "refine"
    cli_files, api_files = _files(cli_work), _files(api_work)
    assert len(cli_files) >= 10 and cli_files.keys() == api_files.keys()
    for name, data in cli_files.items():
        assert data == api_files[name], name
    again = pipeline.run(source, api_work, pipeline.DetectOptions(focal=700.0))
    assert again["detect"].skipped == 3 and again["detect"].computed == 0
