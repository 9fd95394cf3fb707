from typer.testing import CliRunner

from monocap.cli.app import app
from synthetic_work import make_work

runner = CliRunner()


def test_report_is_one_self_contained_page(tmp_path):
    work, *_ = make_work(tmp_path, n=4, seed=2, cut_at=2)
    assert (
        runner.invoke(app, ["refine", str(work.root), "--quiet", "--vertices", "300"]).exit_code
        == 0
    )
    (work.root / "fit" / "000003.npz").unlink()
    work.write_failure("fit", 3, "no person detected in this frame")
    res = runner.invoke(app, ["report", str(work.root), "--thumbs", "3"])
    assert res.exit_code == 0, res.output
    page = (work.root / "report.html").read_text()
    assert page.count("<img src='data:image/jpeg;base64,") == 3  # overlays of frames 0-2
    assert page.count("data:image/png;base64,") == 2  # trajectory and quality plots
    assert "src='http" not in page and "href=" not in page  # nothing outside the file
    assert "fit failed: no person detected" in page
    assert "refine fell back to fit" in page  # the cut at frame 2
    assert "show a problem" in page
    # the figures of `monocap eval WORK` without ground truth, per stage
    assert "Consistency (no ground truth)" in page
    assert "<td class='l'>fit</td><td>3/4</td><td>1</td>" in page
    assert "<td class='l'>refine</td>" in page


def test_report_needs_results(tmp_path, image_dir):
    from monocap.camera import default_intrinsics
    from monocap.io.sources import open_source
    from monocap.io.workdir import WorkDir

    w = WorkDir(tmp_path / "w")
    w.init(
        open_source(image_dir).info,
        default_intrinsics(64, 48),
        {"start": 0, "end": None, "step": 1},
    )
    res = runner.invoke(app, ["report", str(w.root)])
    assert res.exit_code == 11 and "monocap run" in res.output


def test_report_of_several_people_shows_every_person(tmp_path):
    """Thumbnails draw every person in its colour, the table has a row per person and
    frame, and the 3D view holds every character (tests/export/people_workdata.py: track 2
    in frames 0-3, track 5 from frame 2)."""
    import base64
    import json
    import re
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "export"))
    from export_workdata import default_model
    from people_workdata import make_people_work

    from monocap.export.glb import read_glb
    from monocap.viz.viewer import find_three

    work = make_people_work(tmp_path, default_model(), n_frames=4)
    res = runner.invoke(app, ["report", str(work.root), "--thumbs", "4"])
    assert res.exit_code == 0, res.output
    page = (work.root / "report.html").read_text()
    assert page.count("<img src='data:image/jpeg;base64,") == 4
    assert "<th>track</th>" in page
    rows = re.findall(r"<tr[^>]*><td>(\d+)</td><td>(\d+)</td>", page)
    assert rows == [("0", "2"), ("1", "2"), ("2", "2"), ("2", "5"), ("3", "2"), ("3", "5")]
    if find_three() is not None:
        data = json.loads(re.search(r"id='mc-viewer-data'>(.*?)</script>", page).group(1))
        assert data["people"] == [2, 5] and data["frames"] == [0, 1, 2, 3]
        blob = base64.b64decode(re.search(r"id='mc-glb'>(.*?)</script>", page).group(1))
        doc, _ = read_glb(blob)
        assert doc["asset"]["extras"]["monocap"]["people"] == [2, 5]
