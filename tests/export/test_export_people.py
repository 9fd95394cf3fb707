"""Export of several people: one .glb with a character per person on one clock, a file per
person for the other formats, ``--person`` for one."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from gltf_player import skinned_vertices
from people_workdata import make_people_work, person_params
from test_glb import validate

from monocap.body import skin_mesh
from monocap.errors import UsageError
from monocap.export.glb import read_glb
from monocap.export.mesh import split_at_seams
from monocap.export.rig import to_y_up
from monocap.export.target import export_work

FPS = 25.0


@pytest.fixture
def people_work(tmp_path: Path, model):
    return make_people_work(tmp_path, model, fps=FPS)


def _person_doc(doc: dict, k: int) -> dict:
    """The document with person ``k``'s mesh and skin first and only its channels."""
    group = [i for i, n in enumerate(doc["nodes"]) if "mesh" in n][k]
    mine: set[int] = set()
    todo = [group]
    while todo:
        n = todo.pop()
        mine.add(n)
        todo += doc["nodes"][n].get("children", [])
    anim = doc["animations"][0]
    chans = [c for c in anim["channels"] if c["target"]["node"] in mine]
    mesh = next(n["mesh"] for i, n in enumerate(doc["nodes"]) if i in mine and "mesh" in n)
    skin = next(n["skin"] for i, n in enumerate(doc["nodes"]) if i in mine and "skin" in n)
    return {
        **doc,
        "meshes": [doc["meshes"][mesh]],
        "skins": [doc["skins"][skin]],
        "scenes": [{"nodes": [group]}],
        "animations": [{**anim, "channels": chans}],
    }


def test_one_glb_holds_every_person_on_one_clock(people_work, model, tmp_path) -> None:
    out = tmp_path / "all.glb"
    result = export_work(people_work.root, out, model)
    assert result.people == (2, 5) and result.files == (out,)
    assert "people 2, 5" in result.summary()
    doc, blob = read_glb(out.read_bytes())
    meshes = [n for n in doc["nodes"] if "mesh" in n]
    assert [n["name"] for n in meshes] == ["person 2", "person 5"]
    assert [n["extras"]["monocap_person"] for n in meshes] == [2, 5]
    assert doc["asset"]["extras"]["monocap"]["people"] == [2, 5]
    assert len(doc["meshes"]) == 2 and len(doc["skins"]) == 2 and len(doc["cameras"]) == 1
    split = split_at_seams(model)
    for k, pid in enumerate((2, 5)):
        one = _person_doc(doc, k)
        for frame in (2, 4):  # times count from frame 0 for both people
            ours = to_y_up(skin_mesh(model, person_params(model, pid, frame)))
            theirs = skinned_vertices(one, blob, frame / FPS)
            assert np.abs(theirs - ours[split.source]).max() < 2e-5, (pid, frame)
    if shutil.which("node") is not None:
        issues = validate(out)["issues"]
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:10]


def test_a_file_per_person_and_one_person_alone(people_work, model, tmp_path) -> None:
    out = tmp_path / "motion.bvh"
    result = export_work(people_work.root, out, model)
    files = (tmp_path / "motion_person2.bvh", tmp_path / "motion_person5.bvh")
    assert result.files == files and all(f.is_file() for f in files) and not out.exists()
    assert result.frames == tuple(range(6)) and result.gaps == ()
    alone = export_work(people_work.root, tmp_path / "five.bvh", model, person=5)
    assert alone.frames == (2, 3, 4, 5) and alone.gaps == (0, 1)
    assert (tmp_path / "five.bvh").read_bytes() == files[1].read_bytes()
    with pytest.raises(UsageError, match="people: 2, 5"):
        export_work(people_work.root, tmp_path / "x.bvh", model, person=3)


def test_person_zero_of_a_one_person_work(work, model, tmp_path) -> None:
    a = export_work(work.root, tmp_path / "a.bvh", model)
    b = export_work(work.root, tmp_path / "b.bvh", model, person=0)
    assert a.people == () and (tmp_path / "a.bvh").read_bytes() == (tmp_path / "b.bvh").read_bytes()
    assert b.frames == a.frames
    with pytest.raises(UsageError):
        export_work(work.root, tmp_path / "c.bvh", model, person=1)
