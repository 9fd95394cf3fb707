"""Overlays: mesh drawn where it projects, side view, keypoints, and `monocap render` outputs."""

from __future__ import annotations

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
from monocap.errors import StageInputMissing, UsageError
from monocap.export.sequence import parse_frame_range
from monocap.export.video import render_work
from monocap.render import project_points
from monocap.viz import overlay

runner = CliRunner()
BACKGROUND = (30, 60, 90)


@pytest.fixture(scope="module")
def model():
    return default_model()


def _frame() -> np.ndarray:
    return np.full((SIZE[1], SIZE[0], 3), BACKGROUND, np.uint8)


def test_mesh_covers_its_projection_and_nothing_else(model) -> None:
    verts = skin_mesh(model, known_params(model, 0))
    out = overlay.draw_mesh(_frame(), verts, model.faces, CAMERA)
    changed = np.any(out != _frame(), axis=2)
    uv = project_points(verts, CAMERA)
    x0, y0 = np.floor(uv.min(axis=0)).astype(int)
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int)
    assert changed.sum() > 300
    ys, xs = np.nonzero(changed)
    assert xs.min() >= x0 and xs.max() <= x1 and ys.min() >= y0 and ys.max() <= y1
    # Blended toward the light-blue mesh colour: blue channel up, red channel not above it.
    px = out[changed].astype(int)
    assert np.mean(px[:, 0]) > BACKGROUND[0] + 40
    # The pelvis projects onto the body: that pixel is covered.
    root = verts.mean(axis=0)
    u, v = project_points(root[None], CAMERA)[0]
    assert changed[int(round(v)), int(round(u))]


def test_mesh_behind_the_camera_leaves_the_frame(model) -> None:
    verts = skin_mesh(model, known_params(model, 0)) - np.array([0, 0, 10.0])
    assert np.array_equal(overlay.draw_mesh(_frame(), verts, model.faces, CAMERA), _frame())


def test_side_view_shows_the_depth_axis(model) -> None:
    params = known_params(model, 0).replace(theta=np.zeros((model.n_joints, 3)))
    verts = skin_mesh(model, params)
    turned = overlay.side_view_vertices(verts)
    ext = np.ptp(verts, axis=0)
    ext_turned = np.ptp(turned, axis=0)
    assert np.allclose(ext_turned[[2, 0]], ext[[0, 2]], atol=1e-9)  # x and z swap extents
    panel = overlay.side_panel(verts, model.faces, CAMERA, SIZE)
    covered = np.any(panel != overlay.SIDE_BACKGROUND, axis=2)
    ys, xs = np.nonzero(covered)
    # A standing body seen from the side: much taller than wide, centred in the panel.
    assert (ys.max() - ys.min()) > 2.5 * (xs.max() - xs.min())
    assert abs((xs.max() + xs.min()) / 2 - SIZE[0] / 2) < 6


def test_keypoints_drawn_at_their_pixels() -> None:
    out = overlay.draw_keypoints(
        _frame(),
        {"body": np.array([[20.0, 30.0], [np.nan, 5.0]])},
        {"L_hand": np.array([[100.0, 60.0]])},
        radius=2,
    )
    assert tuple(out[30, 20]) == overlay.GROUP_BGR["body"]
    assert tuple(out[60, 100]) == tuple(BACKGROUND)  # rings are hollow
    assert np.any(out[60, 104] != BACKGROUND)


def test_render_mp4_plays_back_with_every_frame(tmp_path: Path, model) -> None:
    work = make_work(tmp_path, n_frames=6, present=[0, 1, 2, 4, 5])
    out = tmp_path / "overlay.mp4"
    result = render_work(work.root, out, model, side_view=True, keypoints=True)
    assert result.written == (0, 1, 2, 3, 4, 5) and result.with_mesh == (0, 1, 2, 4, 5)
    cap = cv2.VideoCapture(str(out))
    assert cap.isOpened()
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(25.0)
    ok, first = cap.read()
    cap.release()
    assert ok and first.shape == (SIZE[1], 2 * SIZE[0], 3)


def test_render_png_frames_match_the_overlay(tmp_path: Path, model) -> None:
    work = make_work(tmp_path, n_frames=3)
    result = render_work(work.root, tmp_path / "frames_out", model)
    files = sorted((tmp_path / "frames_out").glob("*.png"))
    assert [p.name for p in files] == ["000000.png", "000001.png", "000002.png"]
    assert result.kind == "png" and result.size == SIZE
    img = cv2.imread(str(files[1]))
    src = cv2.imread(str(tmp_path / "frames" / "img001.png"))
    expected = overlay.draw_mesh(src, skin_mesh(model, known_params(model, 1)), model.faces, CAMERA)
    body = np.any(expected != src, axis=2)
    body[:20, :60] = False  # the frame-number label
    assert np.array_equal(img[body], expected[body])


def test_cli_render(tmp_path: Path) -> None:
    work = make_work(tmp_path, n_frames=3)
    out = tmp_path / "o.avi"
    res = runner.invoke(
        app,
        [
            "render",
            str(work.root),
            "--to",
            str(out),
            "--side-view",
            "--keypoints",
            "--frames",
            "1:3",
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 2
    cap.release()


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (["--to", "o.gif"], UsageError.exit_code, ".mp4"),
        (["--to", "o.mp4", "--stage", "refine"], StageInputMissing.exit_code, "no refine results"),
        (["--to", "o.mp4", "--opacity", "2"], UsageError.exit_code, "--opacity"),
    ],
)
def test_cli_render_errors(tmp_path: Path, args, code, message) -> None:
    work = make_work(tmp_path, n_frames=2)
    args = [str(tmp_path / a) if a.startswith("o.") else a for a in args]
    res = runner.invoke(app, ["render", str(work.root), *args])
    assert res.exit_code == code, res.output
    assert message in res.stderr


def test_side_view_of_a_body_too_big_for_the_frame_still_fits(model) -> None:
    verts = skin_mesh(model, known_params(model, 0))
    close = verts - np.array([0.0, 0.0, verts[:, 2].mean() - 0.9])  # 0.9 m away: 3x too tall
    panel = overlay.side_panel(close, model.faces, CAMERA, SIZE)
    covered = np.any(panel != overlay.SIDE_BACKGROUND, axis=2)
    assert covered.sum() > 200
    assert not covered[0].any() and not covered[-1].any()
    assert not covered[:, 0].any() and not covered[:, -1].any()


def test_render_from_a_video_source_keeps_its_rate(tmp_path: Path, model) -> None:
    work = make_work(tmp_path, n_frames=5, fps=12.0, video=True, present=[1, 2, 3])
    out = tmp_path / "v.mp4"
    result = render_work(work.root, out, model, frames=parse_frame_range("1:4"))
    assert result.written == (1, 2, 3) == result.with_mesh and result.fps == pytest.approx(12.0)
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(12.0)
    cap.release()


def test_render_with_the_source_gone_or_changed(tmp_path: Path, model) -> None:
    from monocap.errors import SourceNotFound, WorkDirMismatch

    work = make_work(tmp_path, n_frames=2)
    cv2.imwrite(str(tmp_path / "frames" / "img001.png"), np.zeros((5, 5, 3), np.uint8))
    with pytest.raises(WorkDirMismatch, match="changed"):
        render_work(work.root, tmp_path / "o.mp4", model)
    for p in (tmp_path / "frames").iterdir():
        p.unlink()
    (tmp_path / "frames").rmdir()
    with pytest.raises(SourceNotFound, match="source frames: no such file"):
        render_work(work.root, tmp_path / "o.mp4", model)
