"""Round trips through real Blender (the bpy module): GLB, BVH, FBX and PLY as a user imports them.

Run by ``make test-blender`` (its own environment with bpy, Python 3.11); in the plain
environment these tests skip, saying so. Each file is imported into an empty scene with the
importer's defaults (plus the settings docs/export.md tells users to make), then: bone,
shape-key and frame counts, and the posed joints at three frames against monocap's JSON
export (0.01 mm), the skinned mesh against monocap's own (0.1 mm).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip(
    "bpy", reason="Blender's bpy module is not installed here: run `make test-blender`"
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "export"))
from export_workdata import default_model, known_params, make_work  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from monocap.body import skin_mesh  # noqa: E402
from monocap.export.glb import HELPER_PREFIX, read_glb  # noqa: E402
from monocap.export.livelink import LIVE_LINK_SHAPES  # noqa: E402
from monocap.export.rig import Z_UP, export_names  # noqa: E402
from monocap.export.target import export_work  # noqa: E402

N_FRAMES, FPS = 6, 25.0
CHECK_FRAMES = (0, 2, 5)
JOINT_TOL = 1e-5  # 0.01 mm
MESH_TOL = 1e-4


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("blender")
    work = make_work(root, n_frames=N_FRAMES, fps=FPS)
    model = default_model()
    out = {}
    for kind in ("glb", "bvh", "fbx", "json", "ply"):
        export_work(work.root, root / f"capture.{kind}", model)
        out[kind] = root / f"capture.{kind}"
    out["work"] = work.root
    return out


@pytest.fixture(scope="module")
def reference(files) -> dict:
    """The JSON export's joints (F, J, 3) in Blender's axes (Z up), keyed by exported name."""
    doc = json.loads(files["json"].read_text())
    names = export_names(doc["joint_names"])
    joints = np.array([f["joints3d"] for f in doc["per_frame"]]) @ Z_UP.T
    return {"names": names, "joints": joints}


def empty_scene(fps: float | None = None) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if fps is not None:  # what docs/export.md says to set before importing a .glb
        bpy.context.scene.render.fps = round(fps)
        bpy.context.scene.render.fps_base = 1.0


def armature():
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(arms) == 1
    return arms[0]


def key_range(obj) -> tuple[int, int]:
    start, end = obj.animation_data.action.frame_range
    return round(start), round(end)


def skeleton_bones(arm) -> list[str]:
    """The armature's bones that are the model's joints (not the .glb's helper joints)."""
    return [b.name for b in arm.data.bones if not b.name.startswith(HELPER_PREFIX)]


def posed_heads(arm, frame: int, root_tail: str | None = None) -> dict[str, np.ndarray]:
    """World positions of every joint's head at ``frame`` (``root_tail``: that bone's tail)."""
    bpy.context.scene.frame_set(frame)
    out = {}
    for pb in arm.pose.bones:
        if pb.name.startswith(HELPER_PREFIX):
            continue
        point = pb.tail if pb.name == root_tail else pb.head
        out[pb.name] = np.array(arm.matrix_world @ point)
    return out


def check_joints(arm, reference, first_frame: int, root_tail: str | None = None) -> None:
    names = reference["names"]
    for f in CHECK_FRAMES:
        heads = posed_heads(arm, first_frame + f, root_tail)
        assert set(heads) == set(names)
        got = np.stack([heads[n] for n in names])
        err = np.linalg.norm(got - reference["joints"][f], axis=1)
        assert err.max() < JOINT_TOL, (f, names[int(err.argmax())], err.max())


def body_mesh():
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys]
    assert len(meshes) == 1
    return meshes[0]


def evaluated_vertices(obj, frame: int, subframe: float = 0.0) -> np.ndarray:
    """(V, 3) world positions of the evaluated (skinned, shape-keyed) mesh at that time."""
    bpy.context.scene.frame_set(frame, subframe=subframe)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    world = np.array(obj.matrix_world)
    return co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]


def check_mesh(obj, first_frame: int, tol: float = MESH_TOL) -> None:
    """The evaluated (skinned, shape-keyed) mesh lies on monocap's own, frame by frame."""
    model = default_model()
    for f in (0, 5):
        got = evaluated_vertices(obj, first_frame + f)
        ours = skin_mesh(model, known_params(model, f)) @ Z_UP.T
        dist, _ = cKDTree(ours).query(got)
        assert dist.max() < tol, (f, dist.max())
        back, _ = cKDTree(got).query(ours)
        assert back.max() < tol  # and every vertex of ours is there


def check_shape_keys(obj, first_frame: int) -> None:
    keys = obj.data.shape_keys.key_blocks
    assert len(keys) == 1 + 52  # Basis + the ARKit blendshapes
    assert {k.name.lower() for k in keys[1:]} == {n.lower() for n in LIVE_LINK_SHAPES}
    model = default_model()
    bpy.context.scene.frame_set(first_frame + 2)
    e = list(model.expr_names).index("jawOpen")
    assert keys["jawOpen"].value == pytest.approx(known_params(model, 2).sigma[e], abs=1e-5)


def test_glb_in_blender(files, reference) -> None:
    empty_scene(FPS)
    bpy.ops.import_scene.gltf(filepath=str(files["glb"]))
    arm = armature()
    assert arm.name == "capture" and len(skeleton_bones(arm)) == 104
    # The helper joints come in as bones too: three per helper, one per joint copy.
    doc, _ = read_glb(files["glb"].read_bytes())
    helpers = [n["name"] for n in doc["nodes"] if n["name"].startswith(HELPER_PREFIX)]
    assert len(helpers) > 100 and len(arm.data.bones) == 104 + len(helpers)
    assert "wrist_L" in arm.data.bones and bpy.context.scene["monocap_fps"] == FPS
    # No empty left beside the mesh: the mesh "body" is the armature's child.
    assert not [o.name for o in bpy.data.objects if o.type == "EMPTY"]
    mesh = body_mesh()
    assert mesh.name == "body" and mesh.parent == arm
    start, end = key_range(arm)
    assert end - start + 1 == N_FRAMES  # keys on whole frames at the capture's rate
    check_joints(arm, reference, start)
    check_shape_keys(mesh, start)
    check_mesh(mesh, start)


def test_bvh_in_blender(files, reference, capfd) -> None:
    empty_scene()
    bpy.ops.import_anim.bvh(filepath=str(files["bvh"]), update_scene_fps=True)
    assert "zero length" not in capfd.readouterr().out
    arm = armature()
    assert len(arm.data.bones) == 104 and bpy.context.scene.render.fps == round(FPS)
    start, end = key_range(arm)
    assert end - start + 1 == N_FRAMES
    # The BVH root bone runs from its stub up to the model's root: compare its tail.
    check_joints(arm, reference, start, root_tail="root")


def test_fbx_in_blender(files, reference) -> None:
    empty_scene()
    bpy.ops.import_scene.fbx(filepath=str(files["fbx"]))
    assert bpy.context.scene.render.fps == round(FPS)  # the file's time mode
    arm = armature()
    assert len(arm.data.bones) == 104 and "wrist_L" in arm.data.bones
    assert sorted(o.type for o in bpy.data.objects) == ["ARMATURE", "CAMERA", "MESH"]
    mesh = body_mesh()
    assert mesh.name == "body"
    start, end = key_range(arm)
    assert end - start + 1 == N_FRAMES
    check_joints(arm, reference, start)
    check_shape_keys(mesh, start)
    check_mesh(mesh, start)


def test_fbx_for_four_influences_in_blender(files, reference, tmp_path) -> None:
    """``--max-influences 4``: the helper joints come as bones, every vertex has at most
    four weights, and the mesh stays within 3 mm of the full skinning (the four-influence
    error measured in docs/export.md; here the test motion's is well under a millimetre)."""
    out = tmp_path / "four.fbx"
    export_work(files["work"], out, default_model(), max_influences=4)
    empty_scene()
    bpy.ops.import_scene.fbx(filepath=str(out))
    arm = armature()
    assert len(skeleton_bones(arm)) == 104 and len(arm.data.bones) > 104 + 100
    mesh = body_mesh()
    counts = [sum(g.weight > 0 for g in v.groups) for v in mesh.data.vertices]
    assert max(counts) <= 4
    start, _ = key_range(arm)
    check_joints(arm, reference, start)
    check_mesh(mesh, start, tol=1e-3)
    # Keyed twice per frame (fbx.HELPER_KEYS): half-way between frames the helpers hold
    # their own keys, and the mesh stays on the plain FBX's (every influence) there too.
    fcurves = arm.animation_data.action.fcurves
    frames = {round(k.co[0] - start, 3) for fc in fcurves for k in fc.keyframe_points}
    assert frames == {f / 2 for f in range(2 * (N_FRAMES - 1) + 1)}
    halfway = {f: evaluated_vertices(mesh, start + f, 0.5) for f in (0, 3)}
    empty_scene()
    bpy.ops.import_scene.fbx(filepath=str(files["fbx"]))
    plain = body_mesh()
    start, _ = key_range(armature())
    for f, got in halfway.items():
        dist, _ = cKDTree(evaluated_vertices(plain, start + f, 0.5)).query(got)
        assert dist.max() < 1e-3, (f, dist.max())


def test_ply_stands_up_in_blender(files) -> None:
    empty_scene()
    first = sorted(files["ply"].with_suffix("").glob("*.ply"))[0]
    bpy.ops.wm.ply_import(filepath=str(first))
    obj = bpy.context.selected_objects[0]
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    extent = co.max(axis=0) - co.min(axis=0)
    assert int(np.argmax(extent)) == 2  # standing along Blender's Z
    model = default_model()
    ours = skin_mesh(model, known_params(model, 0)) @ Z_UP.T
    assert cKDTree(ours).query(co)[0].max() < 1e-5
