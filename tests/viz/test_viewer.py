"""The report's 3D view in headless Chromium: it loads offline and shows the mesh where it is.

The page is opened by Debian's chromium through playwright-core (both installed by
``make browser`` / ``make install``); the slider is moved to a frame as a user would, and
the canvas's screenshot must hold the skinned mesh's silhouette where the capture camera
sees it (projected here independently of three.js).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "export"))
from export_workdata import CAMERA, SIZE, default_model, known_params, make_work

from monocap.body import skin_mesh
from monocap.cli.app import app
from monocap.render import rasterize
from monocap.viz.viewer import BACKGROUND, VIEW_WIDTH, find_three, node_modules

SCRIPT = Path(__file__).with_name("viewer_shot.js")
CHROMIUM = os.environ.get("MONOCAP_CHROMIUM", "/usr/bin/chromium")


def _missing() -> str | None:
    """Why the browser test cannot run here, or None."""
    if shutil.which("node") is None:
        return "Node.js is not installed (the 3D view's libraries come from npm)"
    if not (node_modules() / "playwright-core").is_dir() or find_three() is None:
        return f"three / playwright-core are not in {node_modules()}: run `make install`"
    if not Path(CHROMIUM).exists():
        return f"Debian's chromium is not installed ({CHROMIUM}): run `make browser`"
    return None


def expected_mask(
    frame: int, width: int, height: int, centre: tuple[float, float] | None = None
) -> np.ndarray:
    """The mesh's silhouette (H, W) bool through the capture camera scaled to the canvas,
    from monocap's own rasteriser; ``centre`` the principal point in source pixels."""
    model = default_model()
    verts = skin_mesh(model, known_params(model, frame))
    s = width / SIZE[0]
    cx, cy = centre or (CAMERA.cx, CAMERA.cy)
    # Pixel centres: ours at integers, WebGL's at +0.5.
    cam = (CAMERA.fx * s, CAMERA.fy * s, cx * s - 0.5, cy * s - 0.5)
    return rasterize(verts, model.faces, cam, (0, 0, width, height)).tri_id >= 0


def shoot(report: Path, frame: int, tmp_path: Path) -> np.ndarray:
    """The canvas (H, W, 3) BGR after moving the slider to ``frame``, checked for errors."""
    canvas, page = tmp_path / "canvas.png", tmp_path / "page.png"
    proc = subprocess.run(
        ["node", str(SCRIPT), str(report), str(frame), str(canvas), str(page)],
        capture_output=True,
        text=True,
        env={**os.environ, "NODE_PATH": str(node_modules())},
        timeout=180,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["ready"] and not out["errors"], out
    assert out["label"].startswith(f"frame {frame} ")
    return cv2.imread(str(canvas))


def silhouette(shot: np.ndarray) -> np.ndarray:
    bg = np.array([int(BACKGROUND[i : i + 2], 16) for i in (5, 3, 1)])  # BGR
    return np.abs(shot.astype(int) - bg).max(axis=2) > 30


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("viewer")
    work = make_work(root, n_frames=6)
    res = CliRunner().invoke(app, ["report", str(work.root), "--thumbs", "2"])
    assert res.exit_code == 0, res.output
    return work.root / "report.html"


def test_report_page_carries_the_viewer_offline(report) -> None:
    if find_three() is None:
        pytest.skip(f"three.js is not in {node_modules()}: run `make install`")
    page = report.read_text()
    assert "id='mc-canvas'" in page and "id='mc-glb'" in page
    assert "Permission is hereby granted" in page  # three.js's MIT licence text
    assert "src='http" not in page and 'src="http' not in page and "https://unpkg" not in page


def test_viewer_screenshot_shows_the_mesh_where_the_camera_sees_it(report, tmp_path) -> None:
    reason = _missing()
    if reason:
        pytest.skip(reason)
    frame = 3
    shot = shoot(report, frame, tmp_path)
    height, width = shot.shape[:2]
    assert width == VIEW_WIDTH and height == round(VIEW_WIDTH * SIZE[1] / SIZE[0])
    seen = silhouette(shot)
    want = expected_mask(frame, width, height)
    assert want.sum() > 2000 and iou(seen, want) > 0.93, iou(seen, want)
    # The silhouette of another frame fits worse: the slider really moved the mesh.
    assert iou(seen, expected_mask(0, width, height)) < iou(seen, want)


def test_viewer_follows_the_principal_point(tmp_path) -> None:
    """A principal point off the image centre shifts the view as it shifts the video."""
    reason = _missing()
    if reason:
        pytest.skip(reason)
    work = make_work(tmp_path / "w", n_frames=3)
    meta = json.loads((work.root / "meta.json").read_text())
    meta["camera"]["cx"], meta["camera"]["cy"] = 60.0, 50.0
    (work.root / "meta.json").write_text(json.dumps(meta))
    res = CliRunner().invoke(app, ["report", str(work.root), "--thumbs", "1"])
    assert res.exit_code == 0, res.output
    shot = shoot(work.root / "report.html", 2, tmp_path)
    seen = silhouette(shot)
    height, width = shot.shape[:2]
    shifted = expected_mask(2, width, height, centre=(60.0, 50.0))
    assert iou(seen, shifted) > 0.93 and iou(seen, expected_mask(2, width, height)) < 0.5
