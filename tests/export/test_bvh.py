"""BVH round trip: parse our file with the `bvh` package, FK reproduces the 3D joints."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bvh import Bvh
from export_workdata import known_params
from scipy.spatial.transform import Rotation

from monocap.body import posed_joints
from monocap.export.bvh import ROOT_STUB
from monocap.export.rig import export_names, rotations_to_y_up, to_y_up
from monocap.export.target import export_work

_AXIS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}


def bvh_forward_kinematics(mocap: Bvh) -> tuple[list[str], np.ndarray]:
    """Joint positions (F, J, 3) from a parsed BVH, channels applied in their listed order."""
    names = mocap.get_joints_names()
    n_f = mocap.nframes
    pos = np.zeros((n_f, len(names), 3))
    glob = np.zeros((n_f, len(names), 3, 3))
    for j, name in enumerate(names):
        chans = mocap.joint_channels(name)
        values = np.asarray(mocap.frames_joint_channels(name, chans), float)
        rot_chans = [c for c in chans if c in _AXIS]
        seq = "".join(_AXIS[c] for c in rot_chans)  # upper case: intrinsic, as BVH means
        cols = [chans.index(c) for c in rot_chans]
        local = Rotation.from_euler(seq, values[:, cols], degrees=True).as_matrix()
        offset = np.asarray(mocap.joint_offset(name), float)
        parent = mocap.joint_parent_index(name)
        if parent < 0:
            pcols = [chans.index(c) for c in ("Xposition", "Yposition", "Zposition")]
            pos[:, j] = offset + values[:, pcols]
            glob[:, j] = local
        else:
            pos[:, j] = pos[:, parent] + np.einsum("fab,b->fa", glob[:, parent], offset)
            glob[:, j] = glob[:, parent] @ local
    return names, pos


def test_bvh_fk_reproduces_joints_within_1mm(work, model, tmp_path: Path) -> None:
    out = tmp_path / "capture.bvh"
    result = export_work(work.root, out, model)
    mocap = Bvh(out.read_text())
    assert mocap.nframes == 6 and mocap.frame_time == pytest.approx(1 / 25.0, abs=1e-7)
    names, pos = bvh_forward_kinematics(mocap)
    safe = export_names(model.joint_names)
    assert len(names) == model.n_joints and set(names) == set(safe)
    assert "wrist_L" in names and not any("." in n for n in names)
    assert any("finger" in n for n in names) and any("toe" in n for n in names)
    order = [names.index(n) for n in safe]
    root = int(np.flatnonzero(model.parents < 0)[0])
    for f, index in enumerate(result.frames):
        p = known_params(model, index)
        ours = to_y_up(posed_joints(model, p))
        err = np.linalg.norm(pos[f, order] - ours, axis=1)
        err[root] = 0.0  # the root's head is the stub's, below the model's root
        assert err.max() < 1e-3, (index, model.joint_names[int(err.argmax())], err.max())
        # The stub's head is ROOT_STUB below the model's root, in the root's posed frame.
        glob = rotations_to_y_up(Rotation.from_rotvec(p.theta[root]).as_matrix())
        assert np.allclose(
            pos[f, names.index(safe[root])], ours[root] - glob @ ROOT_STUB, atol=1e-5
        )


def test_bvh_has_no_zero_length_bone(work, model, tmp_path: Path) -> None:
    """Every joint's children (or end site) start away from its head, as Blender needs."""
    out = tmp_path / "capture.bvh"
    export_work(work.root, out, model)
    mocap = Bvh(out.read_text())
    names = mocap.get_joints_names()
    parent = {n: mocap.joint_parent_index(n) for n in names}
    for j, name in enumerate(names):
        kids = [np.asarray(mocap.joint_offset(c), float) for c in names if parent[c] == j]
        tail = np.mean(kids, axis=0) if kids else None
        if tail is not None:
            assert np.linalg.norm(tail) > 1e-3, name


def test_bvh_offsets_come_from_the_fitted_shape(work, model, tmp_path: Path) -> None:
    out = tmp_path / "capture.bvh"
    export_work(work.root, out, model)
    mocap = Bvh(out.read_text())
    from monocap.body import rest_joints

    heads = to_y_up(rest_joints(model, known_params(model, 0).phi))
    j = model.joint("lowerleg01.L")
    p = int(model.parents[j])
    assert np.allclose(mocap.joint_offset("lowerleg01_L"), heads[j] - heads[p], atol=2e-6)
    # A rest-shape offset differs from the template's: the shape really is in the file.
    template = to_y_up(model.joints_template)
    assert not np.allclose(mocap.joint_offset("lowerleg01_L"), template[j] - template[p], atol=1e-4)


def test_bvh_fills_gaps_at_the_real_rate(gappy_work, model, tmp_path: Path) -> None:
    out = tmp_path / "gappy.bvh"
    result = export_work(gappy_work.root, out, model)
    assert result.gaps == (2, 3, 6) and result.filled == (2, 3, 6)
    assert result.failed == {6: "no person"}
    mocap = Bvh(out.read_text())
    assert mocap.nframes == 8  # frames 0..7, gaps interpolated
    names, pos = bvh_forward_kinematics(mocap)
    order = [names.index(n) for n in export_names(model.joint_names)]
    for index in result.frames:
        ours = to_y_up(posed_joints(model, known_params(model, index)))
        assert np.abs(pos[index, order][1:] - ours[1:]).max() < 1e-3
    # An interpolated frame's root lies between its neighbours' roots (pelvis_L is there).
    root = names.index("pelvis_L")
    r1, r2, r4 = pos[1, root], pos[2, root], pos[4, root]
    assert np.allclose(r2, r1 + (r4 - r1) / 3, atol=1e-6)
