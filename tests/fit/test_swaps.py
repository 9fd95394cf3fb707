"""Left/right swaps of the detector: found over the sequence, undone (monocap.fit.swaps)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from human import detect_record, random_pose

from monocap.camera import Intrinsics
from monocap.detect.people import Lost, pack
from monocap.detect.record import FrameDetection
from monocap.fit import swaps, synthetic
from monocap.fit.frame import FitSettings
from monocap.fit.measurements import Keypoints2D, Measurements, Orientations, from_detect
from monocap.fit.stage import FitStage, SequenceShape
from monocap.io.sources import open_source
from monocap.io.workdir import SCHEMA_VERSION, WorkDir
from monocap.lift import normalise as nz
from monocap.skeleton import BODY_KEYPOINTS, BODY_PARTS
from monocap.stage import StageContext
from monocap.track.records import fit_persons

N = nz.KEYPOINT_NAMES.index
# A person 300 px tall facing the camera: (x, y) per keypoint of the lifter's layout, their
# left on the image's right.
_LAYOUT = {
    "nose": (0, -140),
    "neck": (0, -110),
    "shoulder": (45, -110),
    "elbow": (60, -60),
    "wrist": (65, -15),
    "hip": (25, 0),
    "knee": (28, 75),
    "ankle": (30, 150),
    "eye": (8, -148),
    "ear": (16, -145),
    "big_toe": (38, 160),
    "small_toe": (48, 158),
    "heel": (28, 155),
}


def front_person(frames: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """uv ``(F, 24, 2)`` px and conf ``(F, 24)`` of a person facing the camera who walks
    sideways and sways a little (2D noise of 1 px)."""
    rng = np.random.default_rng(seed)
    base = np.zeros((nz.N_KEYPOINTS, 2))
    for k, name in enumerate(nz.KEYPOINT_NAMES):
        side = {"L_": 1.0, "R_": -1.0}.get(name[:2], 0.0)
        x, y = _LAYOUT[name[2:] if side else name]
        base[k] = (side * x if side else x, y)
    t = np.arange(frames)[:, None, None]
    uv = base[None] + np.concatenate([320 + 3.0 * t, 240 + 5 * np.sin(0.2 * t)], axis=-1)
    uv = uv + rng.normal(0, 1.0, uv.shape)
    return uv, np.full((frames, nz.N_KEYPOINTS), 0.95)


def swapped_labels(uv, conf, frames):
    uv, conf = uv.copy(), conf.copy()
    idx = np.asarray(frames)
    uv[idx], conf[idx] = swaps.mirror_rows(uv[idx], conf[idx])
    return uv, conf


def test_clean_sequences_keep_their_labels():
    uv, conf = front_person(60)
    assert not swaps.swap_states(uv, conf).any()
    # A person facing away throughout (every frame mirrored, no jump) stays as detected.
    back_uv, back_conf = swapped_labels(uv, conf, range(60))
    assert not swaps.swap_states(back_uv, back_conf).any()


def test_runs_of_swapped_frames_are_found():
    uv, conf = front_person(60)
    runs = [*range(5, 10), *range(30, 33), 45]
    got = swaps.swap_states(*swapped_labels(uv, conf, runs))
    np.testing.assert_array_equal(np.flatnonzero(got), runs)
    # A run at the start, with one jump only, is found too.
    got = swaps.swap_states(*swapped_labels(uv, conf, range(0, 8)))
    np.testing.assert_array_equal(np.flatnonzero(got), np.arange(8))


def test_frames_without_a_body_are_skipped():
    uv, conf = front_person(40)
    uv, conf = swapped_labels(uv, conf, range(10, 16))
    conf[[12, 13, 20]] = 0.0  # lost frames, inside the run and outside it
    got = swaps.swap_states(uv, conf)
    np.testing.assert_array_equal(np.flatnonzero(got), [10, 11, 14, 15])


def test_a_long_run_is_left_as_detected():
    # One jump then 300 frames facing away: relabelling them all would cost more than the
    # jump, so the labels stay (a real turn-round cannot be told from a long swap here).
    uv, conf = front_person(320)
    got = swaps.swap_states(*swapped_labels(uv, conf, range(20, 320)))
    assert not got.any()


def test_facing_the_camera_breaks_a_tie():
    # Two halves of equal length, one of them mirrored: the half facing the camera wins.
    uv, conf = front_person(40)
    got = swaps.swap_states(*swapped_labels(uv, conf, range(20, 40)))
    np.testing.assert_array_equal(np.flatnonzero(got), np.arange(20, 40))
    got = swaps.swap_states(*swapped_labels(uv, conf, range(0, 20)))
    np.testing.assert_array_equal(np.flatnonzero(got), np.arange(0, 20))


def test_a_frame_facing_the_camera_is_never_relabelled():
    # A long take of a person facing away with one frame facing the camera: that frame
    # jumps, but the detector's swaps turn people away from the camera, never towards it.
    uv, conf = front_person(300)
    uv, conf = swapped_labels(uv, conf, [i for i in range(300) if i != 150])
    assert not swaps.swap_states(uv, conf).any()
    # Without that bound the single frame would be the cheaper one to relabel.
    free = swaps.swap_states(uv, conf, max_facing=1.0)
    np.testing.assert_array_equal(np.flatnonzero(free), [150])


def test_side_views_give_no_jumps():
    uv, conf = front_person(30)
    uv[..., 0] = 320 + 0.02 * (uv[..., 0] - 320)  # left and right nearly on top
    uv, conf = swapped_labels(uv, conf, [10, 11])
    assert not swaps.swap_states(uv, conf).any()


def _measurements(rng) -> Measurements:
    kps = {
        "body": Keypoints2D(rng.normal(size=(18, 2)), rng.random(18)),
        "L_hand": Keypoints2D(rng.normal(size=(21, 2)), rng.random(21)),
        "R_hand": Keypoints2D(rng.normal(size=(21, 2)), rng.random(21)),
        "L_foot": Keypoints2D(rng.normal(size=(3, 2)), rng.random(3)),
    }
    pofs = {
        "body": Orientations(rng.normal(size=(17, 3)), rng.random(17)),
        "R_hand": Orientations(rng.normal(size=(20, 3)), rng.random(20)),
    }
    return Measurements(kps, pofs)


def test_unswap_relabels_and_turns_the_3d_round():
    m = _measurements(np.random.default_rng(1))
    u = swaps.unswap(m)
    b = BODY_KEYPOINTS.index
    ub, mb = u.keypoints["body"].uv, m.keypoints["body"].uv
    np.testing.assert_array_equal(ub[b("L_shoulder")], mb[b("R_shoulder")])
    np.testing.assert_array_equal(ub[b("nose")], mb[b("nose")])
    assert "R_foot" in u.keypoints and "L_foot" not in u.keypoints
    np.testing.assert_array_equal(u.keypoints["R_hand"].uv, m.keypoints["L_hand"].uv)
    np.testing.assert_array_equal(u.pofs["L_hand"].dirs, m.pofs["R_hand"].dirs)
    parts = list(BODY_PARTS)
    left = parts.index((b("neck"), b("L_shoulder")))
    right = parts.index((b("neck"), b("R_shoulder")))
    np.testing.assert_array_equal(
        u.pofs["body"].dirs[left], m.pofs["body"].dirs[right] * [1.0, 1.0, -1.0]
    )
    assert u.pofs["body"].conf[left] == m.pofs["body"].conf[right]
    back = swaps.unswap(u)
    for g in m.keypoints:
        np.testing.assert_array_equal(back.keypoints[g].uv, m.keypoints[g].uv)
    for g in m.pofs:
        np.testing.assert_array_equal(back.pofs[g].dirs, m.pofs[g].dirs)


CAMERA = Intrinsics(400.0, 400.0, 160.0, 120.0, "test")
SWAPPED = (4, 5, 6)


def _mirror_record(rec: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = dict(rec)
    out["body_xy"] = rec["body_xy"][swaps.BODY_MIRROR]
    out["body_conf"] = rec["body_conf"][swaps.BODY_MIRROR]
    out["body_dir"] = rec["body_dir"][swaps.PART_MIRROR] * np.float32([1, 1, -1])
    out["body_dir_conf"] = rec["body_dir_conf"][swaps.PART_MIRROR]
    out["feet_xy"], out["feet_conf"] = rec["feet_xy"][::-1], rec["feet_conf"][::-1]
    for f in ("xy", "conf", "dir", "dir_conf"):
        out[f"L_hand_{f}"], out[f"R_hand_{f}"] = rec[f"R_hand_{f}"], rec[f"L_hand_{f}"]
    return out


def _blank_work(tmp_path) -> WorkDir:
    """A work directory over 12 black frames, with an empty detect folder."""
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(12):
        cv2.imwrite(str(frames / f"{i:03d}.png"), np.zeros((240, 320, 3), np.uint8))
    wd = WorkDir(tmp_path / "work")
    wd.init(open_source(str(frames)).info, CAMERA, {"start": 0, "end": None, "step": 1})
    wd.stage_dir("detect").mkdir(parents=True)
    return wd


@pytest.fixture()
def work(tmp_path, human, km):
    wd = _blank_work(tmp_path)
    truth = random_pose(human, 3, scale=0.2, depth=4.0)
    intr = (CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)
    for i in range(12):
        meas = synthetic.synthetic_measurements(km, truth, intr, np.random.default_rng(i))
        rec = detect_record(meas)
        if i in SWAPPED:
            rec = _mirror_record(rec)
        wd.write_frame(
            "detect", i, {**rec, "fingerprint": f"det{i}", "schema_version": SCHEMA_VERSION}
        )
    return wd


def test_fit_relabels_swapped_frames_and_says_so(work, km):
    ctx = StageContext(work, work.read_meta())
    shape = SequenceShape(np.zeros(km.model.n_shape), "test")
    stage = FitStage(km, "human", shape, FitSettings(pof_source="lifter"))
    # Whichever frame is asked first, the same frames are found (every record is read).
    assert [stage.lifter.swapped(ctx, i) for i in range(11, -1, -1)][::-1] == [
        i in SWAPPED for i in range(12)
    ]
    assert "~" in stage.input_fingerprint(ctx, 5) and "~" not in stage.input_fingerprint(ctx, 11)
    # The lifter reads the swapped frames relabelled: as if they had never been swapped.
    for i in SWAPPED:
        rows = stage.lifter._rows(ctx, i)
        undone = _mirror_record(work.read_frame("detect", i))
        np.testing.assert_allclose(rows[0][0, : len(BODY_KEYPOINTS)], undone["body_xy"])
    record = stage.process(ctx, 5, None, None)
    assert bool(record["lr_swapped"])
    meas = from_detect(work.read_frame("detect", 5))
    pts = record["keypoints"][: len(BODY_KEYPOINTS)].astype(np.float64)
    fx, fy, cx, cy = record["camera"]
    got = np.stack([fx * pts[:, 0] / pts[:, 2] + cx, fy * pts[:, 1] / pts[:, 2] + cy], axis=1)
    fixed = swaps.unswap(meas).keypoints["body"].uv
    # The fit follows the relabelled keypoints (its left shoulder on the detected right one).
    ls = BODY_KEYPOINTS.index("L_shoulder")
    as_detected = meas.keypoints["body"].uv[ls]
    assert np.linalg.norm(got[ls] - fixed[ls]) < np.linalg.norm(got[ls] - as_detected)
    assert not bool(stage.process(ctx, 9, None, None)["lr_swapped"])


def test_each_person_is_relabelled_on_its_own_track(tmp_path, human, km):
    """Records of several people: person 3 swapped on frames 4-6, person 7 never; each
    track's swaps are found over its own frames and enter the fit's fingerprint and record."""
    wd = _blank_work(tmp_path)
    intr = (CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)
    truths = {
        3: random_pose(human, 3, scale=0.2, depth=4.0).replace(t=np.array([-0.5, 0.0, 4.0])),
        7: random_pose(human, 5, scale=0.2, depth=4.0).replace(t=np.array([0.5, 0.0, 4.0])),
    }
    empty = FrameDetection.empty(people=2).to_record()
    for i in range(12):
        people = []
        for pid, truth in truths.items():
            meas = synthetic.synthetic_measurements(km, truth, intr, np.random.default_rng(i + pid))
            rec = {**empty, **detect_record(meas), "presence": np.float32(0.9)}
            people.append((pid, _mirror_record(rec) if pid == 3 and i in SWAPPED else rec))
        wd.write_frame(
            "detect",
            i,
            {
                **pack(people, empty, Lost.none(), 8),
                "fingerprint": f"det{i}",
                "schema_version": SCHEMA_VERSION,
            },
        )
    ctx = StageContext(wd, wd.read_meta())
    shape = SequenceShape(np.zeros(km.model.n_shape), "test")
    stage = FitStage(km, "human", shape, FitSettings(pof_source="lifter"), {3: shape, 7: shape})
    assert [stage.lifter.swapped(ctx, i, 3) for i in range(12)] == [i in SWAPPED for i in range(12)]
    assert not any(stage.lifter.swapped(ctx, i, 7) for i in range(12))
    assert "~3" in stage.input_fingerprint(ctx, 5) and "~" not in stage.input_fingerprint(ctx, 11)
    got = dict(fit_persons(stage.process(ctx, 5, None, None)))
    assert bool(got[3]["lr_swapped"]) and not bool(got[7]["lr_swapped"])
