"""The tracker in the toy world of fakes.py: detection, tracking, loss, hands, face, feet."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from monocap import pof, skeleton
from monocap.camera import default_intrinsics
from monocap.detect import measure
from monocap.detect.geometry import apply_affine
from monocap.detect.record import SOURCE_DETECTOR, SOURCE_NONE, SOURCE_TRACKED, roi_or_none
from monocap.detect.tracker import DetectSettings, TrackState, detect_frame

from . import fakes

W, H = 640, 480
K = default_intrinsics(W, H).matrix()


def _run(nets, centres, settings=None):
    settings = settings or DetectSettings(recheck_every=0)
    state, out = TrackState(), []
    for c in centres:
        rec = detect_frame(nets, fakes.scene(W, H, c), K, state, settings).to_record()
        state = TrackState.from_record(rec)
        out.append(rec)
    return out


def test_detects_then_tracks_then_loses_and_redetects() -> None:
    nets = fake_nets = fakes.fake_networks()
    recs = _run(nets, [(320, 300), (326, 302), None, (300, 290)])
    assert [int(r["body_source"]) for r in recs] == [
        SOURCE_DETECTOR,
        SOURCE_TRACKED,
        SOURCE_NONE,
        SOURCE_DETECTOR,
    ]
    assert [int(r["people"]) for r in recs] == [1, -1, 0, 1]
    assert recs[2]["presence"] == 0 and np.isnan(recs[2]["body_xy"]).all()
    assert not recs[2]["body_S"].any() and np.isnan(recs[2]["track_body_roi"]).all()
    assert fake_nets.pose_detector.calls == 3  # frame 0, the loss on frame 2, frame 3
    for rec, c in zip(recs, [(320, 300), (326, 302), None, (300, 290)], strict=True):
        if c is None:
            continue
        truth = fakes.true_pose(c)[:33]
        body_truth, _ = measure.body_keypoints(truth, np.ones(33))
        assert np.abs(rec["body_xy"] - body_truth).max() < 2.5
        np.testing.assert_allclose(rec["body_landmarks"], truth, atol=2.5)


def test_measurements_match_maps_and_world() -> None:
    rec = _run(fakes.fake_networks(), [(320, 300)])[0]
    assert rec["body_S"].shape == (18, 46, 46) and rec["body_S"].dtype == np.float16
    assert rec["body_L"].shape == (51, 46, 46) and rec["L_hand_L"].shape == (60, 46, 46)
    # S from the network's heatmap peaks where the keypoints are (map resolution ~ 4 px here).
    kp = pof.extract_keypoints(rec["body_S"].astype(np.float32))
    img = apply_affine(rec["body_map_to_image"].astype(np.float64), kp.xy)
    cell = np.linalg.norm(rec["body_map_to_image"][:, 0])  # image pixels per map pixel
    assert np.abs(img - rec["body_xy"]).max() < 0.75 * cell
    # Orientations are unit vectors along the world bones, rotated into the camera.
    d = rec["body_dir"]
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-5)
    world = measure.body_world(fakes.WORLD)
    parts = measure.BODY_PARTS
    bone = world[parts[:, 1]] - world[parts[:, 0]]
    bone /= np.linalg.norm(bone, axis=1, keepdims=True)
    cos = np.sum(bone * d, axis=1)
    assert cos.min() > 0.95  # only the small ray rotation separates them
    ori = pof.extract_pofs(rec["body_L"].astype(np.float32), kp.xy, parts)
    assert np.sum(ori.dirs * d, axis=1)[rec["body_dir_conf"] > 0].min() > 0.99


def test_feet_and_face_records() -> None:
    rec = _run(fakes.fake_networks(), [(320, 250)])[0]
    truth = fakes.true_pose((320, 250))
    np.testing.assert_allclose(rec["feet_xy"][0, 0], truth[31], atol=2.5)  # L big toe
    np.testing.assert_allclose(rec["feet_xy"][1, 2], truth[30], atol=2.5)  # R heel
    assert np.isnan(rec["feet_xy"][:, 1]).all() and (rec["feet_conf"][:, 1] == 0).all()
    assert rec["face_xy"].shape == (len(skeleton.FACE_KEYPOINTS), 2)
    np.testing.assert_array_equal(rec["face_xy"], rec["face_mesh"][skeleton.FACE_MESH_INDEX])
    assert rec["face_presence"] > 0.99 and np.isfinite(rec["track_face_roi"]).all()


def test_hands_flip_right_and_mirror_back() -> None:
    nets = fakes.fake_networks()
    rec = _run(nets, [(320, 300)])[0]
    assert rec["L_hand_presence"] > 0.9 and rec["R_hand_presence"] > 0.9
    for side, flipped in (("L_hand", False), ("R_hand", True)):
        roi = rec[f"{side}_roi"].astype(np.float64)
        c, s = np.cos(roi[4]), np.sin(roi[4])
        local = (rec[f"{side}_xy"] - roi[:2]) @ np.array([[c, -s], [s, c]])  # into ROI axes
        crop = fakes.HAND + 0.5 - 112.0  # canonical, relative to the crop centre
        crop = crop * roi[2] / 224
        if flipped:
            crop[:, 0] *= -1
        np.testing.assert_allclose(local, crop, atol=0.05 * roi[2])
    # The right hand's world x is mirrored back too: thumb to the other side.
    lx = rec["L_hand_dir"][0, 0]
    rx = rec["R_hand_dir"][0, 0]
    assert np.sign(lx) != np.sign(rx)


def test_hidden_wrist_or_unsure_hand_is_missing() -> None:
    rec = _run(fakes.fake_networks(hidden=(15,)), [(320, 300)])[0]
    assert rec["L_hand_presence"] == 0 and np.isnan(rec["L_hand_xy"]).all()
    assert (rec["L_hand_conf"] == 0).all() and not rec["L_hand_L"].any()
    assert rec["R_hand_presence"] > 0.9
    rec = _run(fakes.fake_networks(hand_score=0.2), [(320, 300)])[0]
    assert np.isnan(rec["R_hand_xy"]).all() and rec["R_hand_presence"] < 0.5
    assert np.isnan(rec["track_R_hand_roi"]).all()


def test_recheck_counts_people_but_keeps_tracking() -> None:
    nets = fakes.fake_networks()
    recs = _run(nets, [(320, 300)] * 4, DetectSettings(recheck_every=2))
    assert [int(r["people"]) for r in recs] == [1, -1, 1, -1]
    assert [int(r["body_source"]) for r in recs] == [SOURCE_DETECTOR] + [SOURCE_TRACKED] * 3


def test_hand_lost_in_its_tracked_region_is_looked_for_again() -> None:
    nets = fakes.fake_networks()
    first = _run(nets, [(320, 300)])[0]
    # Track from the region the hand was found in (it holds the pose's wrist).
    state = replace(
        TrackState.from_record(first),
        L_hand=roi_or_none(first["L_hand_roi"]),
        R_hand=roi_or_none(first["R_hand_roi"]),
    )
    assert state.L_hand is not None

    class Scripted(fakes.FakeHand):
        # Unsure in the tracked region of the left hand (first call), sure elsewhere.
        def infer(self, inputs):
            out = super().infer(inputs)
            if len(self.seen) == 1:
                out["Identity_1"] = np.array([[0.1]], np.float32)
            return out

    nets2 = replace(nets, hand_landmarks=Scripted())
    rec = detect_frame(
        nets2, fakes.scene(W, H, (320, 300)), K, state, DetectSettings(recheck_every=0)
    ).to_record()
    assert rec["L_hand_presence"] > 0.9
    assert len(nets2.hand_landmarks.seen) == 3  # left tracked, left re-found, right tracked


def test_parallel_parts_give_the_same_records() -> None:
    from concurrent.futures import ThreadPoolExecutor

    centres = [(320, 300), (324, 301), (328, 303)]
    plain = _run(fakes.fake_networks(), centres)
    state, threaded = TrackState(), []
    with ThreadPoolExecutor(3) as pool:
        for c in centres:
            rec = detect_frame(
                fakes.fake_networks(),
                fakes.scene(W, H, c),
                K,
                state,
                DetectSettings(recheck_every=0),
                pool,
            ).to_record()
            state = TrackState.from_record(rec)
            threaded.append(rec)
    for a, b in zip(plain, threaded, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
