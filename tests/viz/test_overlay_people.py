"""`monocap render` of several people: each in its own colour with its track number."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "export"))
from export_workdata import CAMERA, default_model
from people_workdata import make_people_work, person_params

from monocap.body import skin_mesh
from monocap.errors import UsageError
from monocap.export.video import render_work
from monocap.viz import overlay


@pytest.fixture(scope="module")
def model():
    return default_model()


def _drawn(src, model, people, colored: bool) -> np.ndarray:
    out = src
    for pid, frame in people:
        style = overlay.OverlayStyle(color=overlay.person_color(pid)) if colored else None
        out = overlay.draw_mesh(
            out, skin_mesh(model, person_params(model, pid, frame)), model.faces, CAMERA, style
        )
    return out


def test_every_person_in_its_colour_and_one_alone(tmp_path: Path, model) -> None:
    work = make_people_work(tmp_path, model, n_frames=4)
    result = render_work(work.root, tmp_path / "all", model)
    assert result.with_mesh == (0, 1, 2, 3)
    src = cv2.imread(str(tmp_path / "frames" / "img003.png"))
    img = cv2.imread(str(tmp_path / "all" / "000003.png"))
    expected = _drawn(src, model, [(2, 3), (5, 3)], colored=True)
    body = np.any(expected != src, axis=2)
    body[:20, :60] = False  # the frame-number label
    # The two meshes in their colours, but for the track numbers over the heads.
    assert np.mean(np.all(img[body] == expected[body], axis=1)) > 0.8
    assert overlay.person_color(2) != overlay.person_color(5)
    # Where the numbers are, the image differs from the plain meshes.
    assert np.any(img[~body] != src[~body])
    alone = render_work(work.root, tmp_path / "five", model, person=5)
    assert alone.with_mesh == (2, 3)
    img5 = cv2.imread(str(tmp_path / "five" / "000003.png"))
    expected5 = _drawn(src, model, [(5, 3)], colored=False)
    body5 = np.any(expected5 != src, axis=2)
    body5[:20, :60] = False
    assert np.array_equal(img5[body5], expected5[body5])
    with pytest.raises(UsageError, match="people: 2, 5"):
        render_work(work.root, tmp_path / "x", model, person=4)
