import cv2
from typer.testing import CliRunner

from monocap.cli.app import app
from synthetic_work import make_work

runner = CliRunner()


def test_plot_fit_and_refine(tmp_path):
    work, *_ = make_work(tmp_path, n=4)
    assert (
        runner.invoke(app, ["refine", str(work.root), "--quiet", "--vertices", "400"]).exit_code
        == 0
    )
    res = runner.invoke(
        app, ["plot", str(work.root), "--joint", "L_shoulder", "--joint", "L_hand/L_index4"]
    )
    assert res.exit_code == 0, res.output
    for name in ("trajectory_L_shoulder.png", "trajectory_L_hand_L_index4.png", "quality.png"):
        img = cv2.imread(str(work.root / "plots" / name))
        assert img is not None and img.std() > 5
    res = runner.invoke(app, ["plot", str(work.root), "--joint", "L_elbowz"])
    assert res.exit_code == 2 and "unknown keypoint" in res.output


def test_plot_without_results(tmp_path, image_dir):
    from monocap.camera import default_intrinsics
    from monocap.io.sources import open_source
    from monocap.io.workdir import WorkDir

    w = WorkDir(tmp_path / "w")
    w.init(
        open_source(image_dir).info,
        default_intrinsics(64, 48),
        {"start": 0, "end": None, "step": 1},
    )
    res = runner.invoke(app, ["plot", str(w.root)])
    assert res.exit_code in (4, 11) and "Traceback" not in res.output
