"""CSV (Live Link Face), JSON / NPZ and the per-frame OBJ / PLY folders."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from export_workdata import CAMERA, known_params, make_work

from monocap.body import point_set, points_forward, posed_joints, skin_mesh
from monocap.errors import UsageError
from monocap.export.livelink import HEADER, LIVE_LINK_SHAPES, timecode
from monocap.export.mesh import split_at_seams
from monocap.export.rig import to_y_up, to_z_up
from monocap.export.target import export_work


def test_csv_has_live_link_face_columns_and_weights(gappy_work, model, tmp_path: Path) -> None:
    out = tmp_path / "face.csv"
    result = export_work(gappy_work.root, out, model)
    rows = list(csv.reader(out.read_text().splitlines()))
    assert tuple(rows[0]) == HEADER and len(HEADER) == 2 + 52 + 9
    assert rows[0][2] == "EyeBlinkLeft" and rows[0][54] == "HeadYaw"
    body = rows[1:]
    assert len(body) == len(result.frames) == 5
    lookup = {n.lower(): e for e, n in enumerate(model.expr_names)}
    for row, index in zip(body, result.frames, strict=True):
        assert row[1] == "61"
        sigma = known_params(model, index).sigma
        for c, name in enumerate(LIVE_LINK_SHAPES):
            assert float(row[2 + c]) == pytest.approx(sigma[lookup[name.lower()]], abs=2e-6)
    # Frame 4 at 25 fps is 0.16 s after frame 0: 9.6 frames of the app's 60 per second.
    assert body[0][0] == "00:00:00:00.000" and body[2][0] == "00:00:00:09.600"
    assert body[1][0] == "00:00:00:02.400"  # frame 1: 0.04 s


def test_csv_timecode_is_time_of_day_at_60_fps(work, model, tmp_path: Path) -> None:
    out = tmp_path / "face.csv"
    export_work(work.root, out, model, timecode_start="13:42:09.5")
    rows = list(csv.reader(out.read_text().splitlines()))[1:]
    # 13:42:09.5 is frame 30 of second 09; frame 5 at 25 fps is 0.2 s (12 frames) later.
    assert rows[0][0] == "13:42:09:30.000" and rows[5][0] == "13:42:09:42.000"
    with pytest.raises(UsageError, match="timecode-start"):
        export_work(work.root, out, model, timecode_start="25:00:00")
    with pytest.raises(UsageError, match="timecode-start"):
        export_work(work.root, tmp_path / "a.bvh", model, timecode_start="10:00:00")


def test_timecode_format() -> None:
    assert timecode(0.0) == "00:00:00:00.000"
    assert timecode(3725.5) == "01:02:05:30.000"
    # 1/59.94 s * 61 is 61.06 frames at 60 fps: second 1, frame 01, fraction .061.
    assert timecode(1.0 / 59.94 * 61) == "00:00:01:01.061"
    assert timecode(86400.0 + 1.0) == "00:00:01:00.000"  # past midnight wraps


def test_json_and_npz_hold_joints_keypoints_and_params(gappy_work, model, tmp_path: Path) -> None:
    export_work(gappy_work.root, tmp_path / "cap.json", model)
    export_work(gappy_work.root, tmp_path / "cap.npz", model)
    doc = json.loads((tmp_path / "cap.json").read_text())
    with np.load(tmp_path / "cap.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    assert doc["gaps"] == [2, 3, 6] and doc["failed"] == {"6": "no person"}
    assert list(arrays["frames"]) == [f["frame"] for f in doc["per_frame"]] == [0, 1, 4, 5, 7]
    groups = tuple(model.keypoints)
    pts = point_set(model, groups)
    n_k = sum(len(model.keypoints[g].names) for g in groups)
    assert arrays["keypoints2d"].shape == (5, n_k, 2) and len(doc["keypoint_names"]) == n_k
    for i, index in enumerate(arrays["frames"]):
        p = known_params(model, int(index))
        joints = posed_joints(model, p)
        assert np.allclose(arrays["joints3d"][i], joints, atol=1e-5)
        assert np.allclose(doc["per_frame"][i]["joints3d"], joints, atol=2e-6)
        kp = points_forward(model, p, pts)
        uv = np.stack(
            [
                CAMERA.fx * kp[:, 0] / kp[:, 2] + CAMERA.cx,
                CAMERA.fy * kp[:, 1] / kp[:, 2] + CAMERA.cy,
            ],
            1,
        )
        assert np.allclose(arrays["keypoints2d"][i], uv, atol=1e-3)
        assert np.allclose(doc["per_frame"][i]["keypoints2d"], uv, atol=1e-3)
        assert np.allclose(arrays["theta"][i], p.theta, atol=1e-6)
    assert arrays["time"][2] == pytest.approx(4 / 25.0)
    assert str(arrays["stage"]) == "fit" and doc["stage"] == "fit"


@pytest.mark.parametrize("suffix", ["obj", "ply"])
def test_mesh_folders_with_uvs(work, model, tmp_path: Path, suffix: str) -> None:
    result = export_work(work.root, tmp_path / f"meshes.{suffix}", model, frames=None)
    folder = tmp_path / "meshes"
    assert result.target == folder
    files = sorted(folder.glob(f"*.{suffix}"))
    assert [p.name for p in files] == [f"{i:06d}.{suffix}" for i in range(6)]
    split = split_at_seams(model)
    loaded = trimesh.load(files[2], process=False, maintain_order=True)
    assert loaded.vertices.shape == (len(split.source), 3)
    assert loaded.visual.uv.shape == (len(split.source), 2)
    assert np.allclose(loaded.visual.uv, split.uv, atol=1e-5)
    verts = skin_mesh(model, known_params(model, 2))
    ours = (to_y_up(verts) if suffix == "obj" else to_z_up(verts))[split.source]
    assert np.abs(loaded.vertices - ours).max() < 1e-5
    assert np.array_equal(loaded.faces, split.faces)


@pytest.mark.parametrize(
    ("suffix", "up", "axis"), [("ply", None, 2), ("obj", None, 1), ("ply", "y", 1), ("obj", "z", 2)]
)
def test_mesh_up_axis_defaults_to_what_blender_assumes(
    work, model, tmp_path: Path, suffix: str, up: str | None, axis: int
) -> None:
    """Blender's PLY importer takes Z as up, its OBJ importer Y: the body stands along it."""
    export_work(work.root, tmp_path / f"m.{suffix}", model, up=up)
    loaded = trimesh.load(sorted((tmp_path / "m").glob(f"*.{suffix}"))[0], process=False)
    split = split_at_seams(model)
    verts = skin_mesh(model, known_params(model, 0))
    ours = (to_z_up(verts) if axis == 2 else to_y_up(verts))[split.source]
    assert np.abs(loaded.vertices - ours).max() < 1e-5
    joints = posed_joints(model, known_params(model, 0))
    up_of = to_z_up(joints)[:, 2] if axis == 2 else to_y_up(joints)[:, 1]
    assert up_of[model.joint("head")] > up_of[model.joint("foot.L")] + 1.0


def test_up_is_refused_where_the_axes_are_fixed(work, model, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="--up"):
        export_work(work.root, tmp_path / "a.glb", model, up="z")


def test_csv_head_and_eye_rotations(model) -> None:
    from monocap.export.livelink import rotation_columns

    theta = np.zeros((2, model.n_joints, 3))
    # Frame 0: the head turns 0.3 rad about the camera's y (down) axis, which is -0.3 about
    # the exported Y-up axis; frame 1: the left eye looks 0.2 rad about the camera's x axis.
    theta[0, model.joint("head")] = [0.0, 0.3, 0.0]
    theta[1, model.joint("eye.L")] = [0.2, 0.0, 0.0]
    cols = rotation_columns(model, theta)
    assert np.allclose(cols[0, :3], [-0.3, 0.0, 0.0], atol=1e-9)  # yaw, pitch, roll
    assert np.allclose(cols[0, 3:], 0.0, atol=1e-9)
    assert np.allclose(cols[1, :3], 0.0, atol=1e-9)
    assert np.allclose(cols[1, 3:6], [0.0, 0.2, 0.0], atol=1e-9)  # left eye pitch
    assert np.allclose(cols[1, 6:], 0.0, atol=1e-9)


def test_csv_eye_rotations_follow_the_look_blendshapes(model) -> None:
    from monocap.export.livelink import EYE_LOOK_RAD, rotation_columns

    theta = np.zeros((3, model.n_joints, 3))
    sigma = np.zeros((3, model.n_expr))
    e = {n: i for i, n in enumerate(model.expr_names)}
    sigma[0, e["eyeLookOutLeft"]] = sigma[0, e["eyeLookInRight"]] = 0.5  # both look left
    sigma[1, e["eyeLookUpLeft"]] = sigma[1, e["eyeLookUpRight"]] = 1.0  # both look up
    sigma[2, e["eyeLookDownLeft"]] = 0.4
    cols = rotation_columns(model, theta, sigma)
    half = 0.5 * EYE_LOOK_RAD
    assert np.allclose(cols[0, 3:], [half, 0, 0, half, 0, 0], atol=1e-9)  # yaw +: face's left
    assert np.allclose(cols[1, 3:], [0, -EYE_LOOK_RAD, 0, 0, -EYE_LOOK_RAD, 0], atol=1e-9)
    assert np.allclose(cols[2, 3:], [0, 0.4 * EYE_LOOK_RAD, 0, 0, 0, 0], atol=1e-9)
    assert np.allclose(cols[:, :3], 0.0)  # the head did not move


def test_json_times_follow_fps_override_and_unknown_rate(tmp_path: Path, model) -> None:
    work = make_work(tmp_path, n_frames=3, fps=0.0)
    export_work(work.root, tmp_path / "a.npz", model)
    export_work(work.root, tmp_path / "b.npz", model, fps=10.0)
    with np.load(tmp_path / "a.npz") as a, np.load(tmp_path / "b.npz") as b:
        assert float(a["fps"]) == 0.0 and list(a["time"]) == [0.0, 1.0, 2.0]
        assert float(b["fps"]) == 10.0 and np.allclose(b["time"], [0.0, 0.1, 0.2])
    result = export_work(work.root, tmp_path / "c.bvh", model)
    assert result.fps_assumed and result.fps == 30.0 and "assumed" in result.summary()
