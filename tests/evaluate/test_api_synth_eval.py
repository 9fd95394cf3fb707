"""``pipeline.synth`` / ``pipeline.evaluate`` against ``monocap synth`` / ``monocap eval``:
the same files, byte for byte, and the same errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from typer.testing import CliRunner

from monocap import pipeline
from monocap.cli.app import app
from monocap.errors import BadGroundTruth, UsageError

from .conftest import make_work

runner = CliRunner()


def _files(root):
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.mark.parametrize("fmt", ["png", "jpg"])
def test_synth_api_writes_the_cli_bytes(tmp_path, fmt):
    args = ["--frames", "3", "--size", "96x64", "--seed", "2", "--view", "side"]
    res = runner.invoke(app, ["synth", str(tmp_path / "cli"), *args, "--format", fmt])
    assert res.exit_code == 0, res.output
    options = pipeline.SynthOptions(frames=3, size="96x64", seed=2, view="side", format=fmt)
    done = pipeline.synth(tmp_path / "api", options)
    assert done.ground_truth == tmp_path / "api" / "gt.npz" and done.frames == 3
    assert done.written == tmp_path / "api" / "frames"
    cli, api = _files(tmp_path / "cli"), _files(tmp_path / "api")
    assert len(cli) == 5 and cli == api  # 3 frames, camera.json, gt.npz
    with pytest.raises(UsageError, match="already holds"):
        pipeline.synth(tmp_path / "api", options)
    assert pipeline.synth(tmp_path / "api", options, force=True).frames == 3
    assert _files(tmp_path / "api") == cli


def test_synth_options_are_checked():
    with pytest.raises(UsageError, match="--format"):
        pipeline.SynthOptions(format="gif")
    assert pipeline.SynthOptions(format="mp4").format is pipeline.FrameFormat.mp4
    with pytest.raises(UsageError, match="--size"):
        pipeline.synth("/nonexistent/x", pipeline.SynthOptions(size="big"))


@pytest.mark.parametrize(
    ("args", "options", "name"),
    [
        ([], pipeline.EvalOptions(), "eval.json"),
        (["--stage", "refine"], pipeline.EvalOptions(stage="refine"), "eval-refine.json"),
        (["--in-image-only"], pipeline.EvalOptions(in_image_only=True), "eval.json"),
    ],
)
def test_evaluate_api_writes_the_cli_bytes(tmp_path, gt_dir, sequence, args, options, name):
    kp = sequence.gt["keypoints"] + np.array([0.0, 0.01, 0.02])
    stage = options.stage.value
    cli = make_work(tmp_path / "cli", sequence.gt, keypoints=kp, stage=stage)
    api = make_work(tmp_path / "api", sequence.gt, keypoints=kp, stage=stage)
    res = runner.invoke(app, ["eval", str(cli), "--gt", str(gt_dir), "-q", *args])
    assert res.exit_code == 0, res.output
    done = pipeline.evaluate(api, dataclasses.replace(options, gt=gt_dir))
    assert done.path == api / name
    body = done.scores["groups"]["body"]  # a pure shift: root-relative errors vanish
    assert body["root_error_mm"] == pytest.approx(1000 * np.hypot(0.01, 0.02), rel=1e-3)
    assert body["mpjpe_mm"] < 1e-3
    assert (cli / name).read_bytes() == (api / name).read_bytes()
    assert any("| body |" in line for line in done.table)


def test_evaluate_self_check_and_out(tmp_path, sequence):
    work = make_work(tmp_path / "work", sequence.gt)
    res = runner.invoke(app, ["eval", str(work), "-q", "--out", str(tmp_path / "cli.json")])
    assert res.exit_code == 0, res.output
    done = pipeline.evaluate(work, pipeline.EvalOptions(out=tmp_path / "api.json"))
    assert done.scores["kind"] == "monocap-eval-self" and "fit" in done.scores["stages"]
    assert (tmp_path / "cli.json").read_bytes() == (tmp_path / "api.json").read_bytes()


def test_evaluate_errors(tmp_path, gt_dir, sequence):
    with pytest.raises(UsageError, match="--stage"):
        pipeline.EvalOptions(stage="detect")
    work = make_work(tmp_path / "work", sequence.gt)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"junk")
    with pytest.raises(BadGroundTruth):
        pipeline.evaluate(work, pipeline.EvalOptions(gt=bad))
