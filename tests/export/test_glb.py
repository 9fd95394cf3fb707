"""The .glb: Khronos validator clean, trimesh loads it, and its skinning reproduces our mesh."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh
from export_workdata import known_params
from gltf_player import accessor, key_times, skinned_vertices

from monocap.body import skin_mesh
from monocap.export.glb import read_glb
from monocap.export.influences import skin_with, truncated_influences
from monocap.export.livelink import LIVE_LINK_SHAPES
from monocap.export.mesh import split_at_seams
from monocap.export.rig import export_names, to_y_up
from monocap.export.target import export_work

REPO = Path(__file__).resolve().parents[2]
# `make install` puts the validator here when node exists; override for another location.
NODE_MODULES = Path(
    os.environ.get("MONOCAP_NODE_MODULES", REPO / ".venv" / "node" / "node_modules")
)


@pytest.fixture
def glb_file(gappy_work, model, tmp_path: Path):
    out = tmp_path / "capture.glb"
    return out, export_work(gappy_work.root, out, model)


def test_glb_skinning_reproduces_the_model_mesh(glb_file, model) -> None:
    out, result = glb_file
    doc, blob = read_glb(out.read_bytes())
    split = split_at_seams(model)
    times = key_times(doc, blob)
    for key in (0, 3):
        index = result.frames[key]
        ours = to_y_up(skin_mesh(model, known_params(model, index)))[split.source]
        # A reader of every set (Blender, Unreal, glTF's rule): the model's own mesh.
        theirs = skinned_vertices(doc, blob, times[key])
        assert np.abs(theirs - ours).max() < 2e-5  # float32 storage
        # A reader of JOINTS_0 / WEIGHTS_0 alone, renormalised (three.js): within 3 mm.
        four = skinned_vertices(doc, blob, times[key], sets=1)
        assert np.linalg.norm(four - ours, axis=1).max() < 3e-3


def test_glb_layout_morph_names_and_times(glb_file, model) -> None:
    out, result = glb_file
    doc, blob = read_glb(out.read_bytes())
    names = doc["meshes"][0]["extras"]["targetNames"]
    assert len(names) == 52 and {n.lower() for n in names} == {c.lower() for c in LIVE_LINK_SHAPES}
    assert len(doc["meshes"][0]["primitives"][0]["targets"]) == 52
    # The skin's joints: the model's, then helper joints, all named helper_* (not for
    # retargeting; docs/export.md).
    joints = doc["skins"][0]["joints"]
    assert joints[: model.n_joints] == list(range(model.n_joints)) and len(joints) > 104
    extra = [doc["nodes"][i]["name"] for i in joints[model.n_joints :]]
    assert all(n.startswith("helper_") for n in extra)
    assert not any(doc["nodes"][j]["name"].startswith("helper_") for j in range(model.n_joints))
    times = accessor(doc, blob, doc["animations"][0]["samplers"][0]["input"])[:, 0]
    # Keys at the real frame times: frames 0, 1, 4, 5, 7 at 25 fps, gaps left as time gaps.
    assert np.allclose(times, np.array([0, 1, 4, 5, 7]) / 25.0, atol=1e-6)
    assert doc["asset"]["extras"]["monocap"]["gaps"] == [2, 3, 6]
    node_names = {n["name"] for n in doc["nodes"]}
    hands = model.joint_groups["L_hand"] + model.joint_groups["R_hand"]
    safe = export_names(model.joint_names)
    assert len(hands) >= 30 and {safe[j] for j in hands} <= node_names
    # three.js strips [ ] . : / from names and turns spaces into _: none may be there.
    assert "wrist_L" in node_names and not any(set(n) & set("[].:/ ") for n in node_names)
    # The mesh node is the skeleton's parent (Blender makes it the armature, no empty).
    mesh_node = next(n for n in doc["nodes"] if "mesh" in n)
    root = int(np.flatnonzero(model.parents < 0)[0])
    assert mesh_node["name"] == "capture" and mesh_node["children"] == [root]
    assert doc["scenes"][0]["nodes"][0] == doc["nodes"].index(mesh_node)
    # The frame rate where Blender's importer shows it (scene custom properties).
    assert doc["scenes"][0]["extras"] == {"monocap_fps": 25.0}


def test_documented_retarget_map_names_are_in_the_file(glb_file) -> None:
    """docs/export.md's retarget table is keyed on the exported names: all must exist."""
    import re

    out, _ = glb_file
    doc, _ = read_glb(out.read_bytes())
    nodes = {n["name"] for n in doc["nodes"]}
    text = (REPO / "docs" / "export.md").read_text()
    table = text.split("| Unity Humanoid | Mixamo | monocap (exported) |")[1].split("\n\n")[0]
    names = set()
    for line in table.splitlines()[2:]:
        for name in re.findall(r"`([^`]+)`", line.split("|")[3]):
            names.add(name)
            if name.endswith("_L"):
                names.add(name[:-2] + "_R")
    assert len(names) >= 25 and names <= nodes, sorted(names - nodes)
    assert not any(n.startswith("helper_") for n in names)


def test_glb_has_the_capture_camera(glb_file) -> None:
    from export_workdata import CAMERA, SIZE

    out, _ = glb_file
    doc, _ = read_glb(out.read_bytes())
    cam_nodes = [n for n in doc["nodes"] if "camera" in n]
    assert len(cam_nodes) == 1 and "translation" not in cam_nodes[0]
    persp = doc["cameras"][0]["perspective"]
    assert persp["yfov"] == pytest.approx(2 * np.arctan(SIZE[1] / (2 * CAMERA.fy)))
    assert persp["aspectRatio"] == pytest.approx(SIZE[0] / SIZE[1])


def test_glb_loads_in_trimesh(glb_file, model) -> None:
    out, _ = glb_file
    scene = trimesh.load(out)
    # world + the joints + the mesh node + the camera + the helper nodes
    helper_nodes = [n for n in doc_nodes(out) if n["name"].startswith("helper_")]
    assert len(scene.graph.nodes) == model.n_joints + 3 + len(helper_nodes)
    mesh = next(iter(scene.geometry.values()))
    split = split_at_seams(model)
    assert mesh.vertices.shape == (len(split.source), 3) and len(mesh.faces) == len(model.faces)
    assert mesh.visual.uv.shape == (len(split.source), 2)
    doc, blob = read_glb(out.read_bytes())
    times = accessor(doc, blob, doc["animations"][0]["samplers"][0]["input"])
    assert float(times.max()) == pytest.approx(7 / 25.0, abs=1e-6)  # animation length


def doc_nodes(path: Path) -> list[dict]:
    return read_glb(path.read_bytes())[0]["nodes"]


def validate(path: Path) -> dict:
    """The Khronos validator's report of ``path`` (needs node and the npm package)."""
    if not (NODE_MODULES / "gltf-validator").is_dir():
        pytest.fail(
            f"gltf-validator is not installed in {NODE_MODULES}; run `make install` "
            "(it installs it when node is present)"
        )
    script = Path(__file__).with_name("gltf_validate.js")
    proc = subprocess.run(
        ["node", str(script), str(path)],
        capture_output=True,
        text=True,
        env={**os.environ, "NODE_PATH": str(NODE_MODULES)},
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.skipif(shutil.which("node") is None, reason="Node.js is not installed")
def test_glb_passes_the_khronos_validator(glb_file) -> None:
    out, _ = glb_file
    report = validate(out)
    issues = report["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:10]
    assert report["info"]["hasSkins"] and report["info"]["hasMorphTargets"]
    assert report["info"]["animationCount"] == 1


def test_glb_with_four_influences(work, model, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from monocap.cli.app import app

    out = tmp_path / "four.glb"
    res = CliRunner().invoke(
        app, ["export", str(work.root), "--to", str(out), "--max-influences", "4", "-q"]
    )
    assert res.exit_code == 0, res.output
    doc, blob = read_glb(out.read_bytes())
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    assert "JOINTS_0" in attrs and "JOINTS_1" not in attrs
    w = accessor(doc, blob, attrs["WEIGHTS_0"])
    assert np.allclose(w.sum(axis=1), 1.0, atol=1e-6)
    # Four fitted influences move vertices by millimetres, less than the four strongest do.
    split = split_at_seams(model)
    fitted, truncated = [], []
    for key in range(6):
        ours = to_y_up(skin_mesh(model, known_params(model, key)))[split.source]
        t = key_times(doc, blob)[key]
        fitted.append(np.linalg.norm(skinned_vertices(doc, blob, t) - ours, axis=1))
        p = known_params(model, key)
        trunc = to_y_up(skin_with(model, p, truncated_influences(model, 4)))[split.source]
        truncated.append(np.linalg.norm(trunc - ours, axis=1))
    fitted, truncated = np.array(fitted), np.array(truncated)
    assert 1e-5 < fitted.max() < 0.75 * truncated.max() and np.median(fitted) < 1e-4
    assert np.percentile(fitted, 99) < np.percentile(truncated, 99)
    if shutil.which("node") is not None:
        issues = validate(out)["issues"]
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0
