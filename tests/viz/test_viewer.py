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


def expected_mask(frame: int, width: int, height: int) -> np.ndarray:
    """The mesh's silhouette (H, W) bool through the capture camera scaled to the canvas,
    from monocap's own rasteriser (the camera's principal point is the image centre)."""
    model = default_model()
    verts = skin_mesh(model, known_params(model, frame))
    s = width / SIZE[0]
    # Pixel centres: ours at integers, WebGL's at +0.5.
    cam = (CAMERA.fx * s, CAMERA.fy * s, width / 2 - 0.5, height / 2 - 0.5)
    return rasterize(verts, model.faces, cam, (0, 0, width, height)).tri_id >= 0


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
    assert out["label"].startswith(f"frame {frame} ") and out["frames"] == list(range(6))
    shot = cv2.imread(str(canvas))
    height, width = shot.shape[:2]
    assert width == VIEW_WIDTH and height == round(VIEW_WIDTH * SIZE[1] / SIZE[0])
    bg = np.array([int(BACKGROUND[i : i + 2], 16) for i in (5, 3, 1)])  # BGR
    seen = np.abs(shot.astype(int) - bg).max(axis=2) > 30
    want = expected_mask(frame, width, height)
    iou = (seen & want).sum() / (seen | want).sum()
    assert want.sum() > 2000 and iou > 0.93, iou
    # The silhouette of another frame fits worse: the slider really moved the mesh.
    other = expected_mask(0, width, height)
    assert (seen & other).sum() / (seen | other).sum() < iou
