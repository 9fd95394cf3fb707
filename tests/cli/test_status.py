import sys
from pathlib import Path

from typer.testing import CliRunner

from monocap.cli.app import app

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import toy_stage

runner = CliRunner()


def test_status_counts_and_exit_code(image_dir: Path, tmp_path: Path):
    work = tmp_path / "work"
    toy = toy_stage.make_app()
    (image_dir / "f2.png").write_bytes(b"bad")
    assert (
        runner.invoke(
            toy, ["toy", str(image_dir), "--out", str(work), "--quiet", "--end", "6"]
        ).exit_code
        == 0
    )
    res = runner.invoke(app, ["status", str(work)])
    assert res.exit_code == 0, res.output
    assert "toy" in res.output and "5" in res.output
    # Widen the selection: frames 6..11 are now missing, and status says so with exit 12.
    assert (
        runner.invoke(
            toy, ["toy", str(image_dir), "--out", str(work), "--quiet", "--shard", "1/2"]
        ).exit_code
        == 0
    )
    res = runner.invoke(app, ["status", str(work)])
    assert res.exit_code == 12
    line = next(ln for ln in res.output.splitlines() if ln.startswith("toy"))
    assert line.split() == ["toy", "5", "1", "6"]


def test_status_of_a_non_work_dir(tmp_path: Path):
    res = runner.invoke(app, ["status", str(tmp_path)])
    assert res.exit_code == 11
    assert "monocap detect" in res.output


def test_version_and_help():
    assert runner.invoke(app, ["--version"]).output.startswith("monocap ")
    assert "status" in runner.invoke(app, ["--help"]).output
