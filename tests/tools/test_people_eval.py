"""tools/people_eval.py: every annotated person is scored against the captured person paired
with it by box overlap, annotation by annotation, pooled per labelled person."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
sys.path.insert(0, str(REPO / "tests" / "export"))
sys.path.insert(0, str(REPO / "tests"))
import people_eval  # noqa: E402
from export_workdata import default_model  # noqa: E402
from people_workdata import make_people_work  # noqa: E402

from evaluate.test_groundtruth import _coco_annotation  # noqa: E402
from monocap.evaluate.groundtruth import standard_from_groups  # noqa: E402
from monocap.evaluate.predictions import project  # noqa: E402
from monocap.fit.stage import SequenceShape, write_shape  # noqa: E402
from monocap.track.records import fit_person  # noqa: E402


def test_each_annotation_gets_its_own_person(tmp_path: Path, capsys) -> None:
    model = default_model()
    work = make_people_work(tmp_path, model, n_frames=4)
    for pid in (2, 5):
        phi = np.zeros(model.n_shape)
        write_shape(work.root / "fit" / f"shape_{pid}.npz", SequenceShape(phi, "t"), model.name)
    frame = 3
    rec = work.read_frame("fit", frame)
    anns = []
    for aid, pid in ((1, 5), (2, 2)):
        one = fit_person(rec, pid)
        groups = [str(g) for g in one["keypoint_groups"]]
        pts, _ = standard_from_groups(one["keypoints"], groups, one["keypoint_starts"])
        ann = _coco_annotation(project(pts, one["camera"]), frame)
        anns.append({**ann, "id": aid})
    labels = tmp_path / "labels.json"
    images = [{"id": i, "file_name": f"img{i:03d}.png"} for i in range(4)]
    labels.write_text(json.dumps({"images": images, "annotations": anns}))
    out = tmp_path / "scores.json"
    assert people_eval.main([str(work.root), str(labels), "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert {a["annotation"]: a["person"] for a in doc["annotations"]} == {1: 5, 2: 2}
    assert all(a["iou"] > 0.99 and a["correct"] == a["points"] > 0 for a in doc["annotations"])
    assert [(p["label"], p["people"], p["pck"]) for p in doc["people"]] == [
        (1, [5], 1.0),
        (2, [2], 1.0),
    ]
    assert "person 1: captured 1/1 by tracks [5], body PCK@0.1 100.0 %" in capsys.readouterr().out


def test_several_label_files_are_one_set_of_labels(tmp_path: Path) -> None:
    """A view's labels and a person labelled by hand in another file: on a frame both are
    annotations of that frame (paired together), their ids kept apart."""
    xy = np.zeros((200, 2))
    files = []
    # File 0: person 1 on frames 1 and 2 (4 images); file 1: person 2 on frame 2 (3 images).
    for k, (frames, person, n_images) in enumerate((([1, 2], 1, 4), ([2], 2, 3))):
        anns = [
            {**_coco_annotation(xy + 100 * (k + 1), f), "id": i + 1, "person": person}
            for i, f in enumerate(frames)
        ]
        images = [{"id": i, "file_name": f"{i:06d}.png"} for i in range(n_images)]
        files.append(tmp_path / f"l{k}.json")
        files[-1].write_text(json.dumps({"images": images, "annotations": anns}))
    people, label_of = people_eval.merge_labels(files)
    assert len(people) == 4
    assert [list(p.ids) for p in people] == [[], [1], [2, people_eval.ID_STRIDE + 1], []]
    assert label_of == {1: 1, 2: 1, people_eval.ID_STRIDE + 1: 2}
    assert people[2].points.shape[0] == people[2].boxes.shape[0] == 2
