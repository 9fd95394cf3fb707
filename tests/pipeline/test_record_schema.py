"""Detect records name the groups as monocap.skeleton.Group does (``L_hand_xy``), since
schema 2; a record of schema 1 (``left_hand_xy``) is not current: no reader uses it and
detect recomputes it (docs/format.md, "Schema versions")."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from monocap import pipeline
from monocap.evaluate.predictions import load_predictions
from monocap.io.npz import read_npz, write_npz
from monocap.io.workdir import SCHEMA_VERSION, Freshness, WorkDir
from monocap.skeleton import KEYPOINT_GROUPS

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "astronaut.png"


def _as_schema_1(path: Path) -> None:
    """Rewrite a detect record as the version before the rename wrote it."""
    rec = read_npz(path)
    old = {}
    for name, value in rec.items():
        for new, before in (("L_hand", "left_hand"), ("R_hand", "right_hand")):
            if name.startswith(f"{new}_") or name.startswith(f"track_{new}_"):
                name = name.replace(new, before, 1)
        old[name] = value
    old["schema_version"] = np.int64(1)
    write_npz(path, old)


def test_records_use_the_group_names_and_old_ones_are_redone(tmp_path, default_models):
    frames = tmp_path / "frames"
    frames.mkdir()
    img = cv2.imread(str(EXAMPLE))
    for i in range(3):
        cv2.imwrite(str(frames / f"{i:02d}.png"), np.roll(img, 4 * i, axis=1))
    work = tmp_path / "work"
    options = pipeline.DetectOptions(focal=700.0)
    assert pipeline.detect(frames, work, options).computed == 3
    wd = WorkDir(work)
    rec = wd.read_frame("detect", 1)
    assert int(rec["schema_version"]) == SCHEMA_VERSION == 2
    prefixes = {g.record_prefix for g in KEYPOINT_GROUPS}
    assert prefixes == {"body", "L_hand", "R_hand", "feet", "face"}
    for p in prefixes - {"feet"}:
        assert f"{p}_xy" in rec and f"{p}_conf" in rec
    for p in ("body", "L_hand", "R_hand"):
        assert {f"{p}_dir", f"{p}_S", f"{p}_L", f"track_{p}_roi"} <= set(rec)
    assert not any(
        name.startswith(("left_", "right_", "track_left", "track_right")) for name in rec
    )

    _as_schema_1(wd.frame_path("detect", 1))
    assert not Freshness(wd).current("detect", 1) and Freshness(wd).current("detect", 0)
    assert wd.read_current("detect", 1) is None
    assert load_predictions(work, "fit", np.arange(3)).has_detect.tolist() == [True, False, True]
    fitted = pipeline.fit(work, pipeline.FitOptions(shape_frames=2))
    assert fitted.computed == 2 and "no detect result" in fitted.failed[1]

    again = pipeline.detect(frames, work, options)
    assert (again.computed, again.skipped) == (1, 2)
    rec = wd.read_frame("detect", 1)
    assert int(rec["schema_version"]) == 2 and "L_hand_xy" in rec and "left_hand_xy" not in rec
    refit = pipeline.fit(work, pipeline.FitOptions(shape_frames=2))
    # frame 1 now fits (and its neighbours again: the lifter reads a window of frames)
    assert refit.computed >= 1 and refit.computed + refit.skipped == 3 and not refit.failed
