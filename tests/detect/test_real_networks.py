"""The default networks on a real photo (skimage's astronaut), through the shipped ONNX path.

Needs the models folder that ``make install`` fills (``$MONOCAP_MODELS`` or
~/.cache/monocap/models); skipped, saying so, without it.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from monocap import pof
from monocap.camera import default_intrinsics
from monocap.detect.geometry import apply_affine
from monocap.detect.networks import DefaultNetworks
from monocap.detect.tracker import DetectSettings, TrackState, detect_frame


@pytest.fixture(scope="module")
def nets(default_models) -> DefaultNetworks:
    return DefaultNetworks.open(default_models)


@pytest.fixture(scope="module")
def astronaut() -> np.ndarray:
    skdata = pytest.importorskip("skimage.data")
    return cv2.cvtColor(skdata.astronaut(), cv2.COLOR_RGB2BGR)


def test_astronaut_body_face_and_orientations(nets, astronaut) -> None:
    k = default_intrinsics(512, 512).matrix()
    state, recs = TrackState(), []
    for _ in range(3):  # detection, then two tracked frames
        rec = detect_frame(nets, astronaut, k, state, DetectSettings()).to_record()
        state = TrackState.from_record(rec)
        recs.append(rec)
    assert [int(r["body_source"]) for r in recs] == [1, 2, 2]
    rec = recs[-1]
    assert rec["presence"] > 0.8 and int(recs[0]["people"]) == 1
    xy, conf = rec["body_xy"], rec["body_conf"]
    nose, neck = xy[0], xy[1]
    assert 200 < nose[0] < 260 and 110 < nose[1] < 160  # her nose, by eye: about (228, 136)
    assert neck[1] > nose[1] + 60  # the neck is below the nose
    assert xy[2, 0] < xy[5, 0]  # her right shoulder is on the image's left
    assert (conf[[0, 1, 2, 5, 14, 15]] > 0.9).all()
    # Left upper arm hangs down and to her side: its POF points down in the image.
    assert rec["body_dir"][4, 1] > 0.5 and rec["body_dir_conf"][4] > 0.5
    # The body's S is the network's heatmap: its maxima sit on the visible landmarks.
    kp = pof.extract_keypoints(rec["body_S"].astype(np.float32))
    back = apply_affine(rec["body_map_to_image"].astype(np.float64), kp.xy)
    cell = np.linalg.norm(rec["body_map_to_image"][:, 0])
    visible = conf > 0.9
    assert np.abs(back - xy)[visible].max() < 1.5 * cell
    # Face: found, its points inside the face region, the eyes level.
    assert rec["face_presence"] > 0.9
    fx = rec["face_xy"]
    assert (np.abs(fx - nose).max(axis=1) < 90).all()
    r_eye, l_eye = fx[10], fx[16]  # outer eye corners
    assert abs(r_eye[1] - l_eye[1]) < 15 and r_eye[0] < l_eye[0]
    # Tracking state for the next frame is stored with the record.
    assert np.isfinite(rec["track_body_roi"]).all() and np.isfinite(rec["track_face_roi"]).all()


def test_empty_frame_has_presence_zero(nets) -> None:
    k = default_intrinsics(320, 240).matrix()
    rec = detect_frame(
        nets, np.full((240, 320, 3), 127, np.uint8), k, TrackState(), DetectSettings()
    ).to_record()
    assert rec["presence"] == 0 and int(rec["people"]) == 0
    assert np.isnan(rec["body_xy"]).all() and not rec["body_S"].any()


def test_cameraman_is_found_though_the_detector_is_unsure(nets) -> None:
    skdata = pytest.importorskip("skimage.data")
    img = cv2.cvtColor(skdata.camera(), cv2.COLOR_GRAY2BGR)
    rec = detect_frame(
        nets, img, default_intrinsics(512, 512).matrix(), TrackState(), DetectSettings()
    ).to_record()
    assert rec["presence"] > 0.9 and int(rec["body_source"]) == 1
    head = rec["body_xy"][0]
    assert 170 < head[0] < 260 and 100 < head[1] < 190  # his face, by eye about (215, 150)


def test_two_people_are_counted_and_the_tracked_one_kept(nets, astronaut) -> None:
    pair = np.concatenate([astronaut, astronaut[:, ::-1]], axis=1)  # (512, 1024)
    k = default_intrinsics(1024, 512).matrix()
    settings = DetectSettings(recheck_every=2)
    state, recs = TrackState(), []
    for _ in range(3):
        rec = detect_frame(nets, pair, k, state, settings).to_record()
        state = TrackState.from_record(rec)
        recs.append(rec)
    assert [int(r["people"]) for r in recs] == [2, -1, 2]
    assert [int(r["body_source"]) for r in recs] == [1, 2, 2]
    noses = [r["body_xy"][0, 0] for r in recs]
    assert max(noses) - min(noses) < 20  # the same person throughout
