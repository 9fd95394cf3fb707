"""One frame of detection with the default networks, tracking from the previous frame.

The person detector runs on the first frame, whenever the body is lost, and every
``recheck_every`` tracked frames (only to count the people in view: the tracked person is
kept). Otherwise the body region comes from the previous frame's landmarks. Each hand's
region comes from the pose's wrist, pinky and index landmarks refined by the re-crop
network, or from the previous frame's hand landmarks while they still overlap it; the face
region from the previous frame's mesh, or from the pose's face landmarks.
"""

from __future__ import annotations

import logging
from concurrent.futures import Executor
from dataclasses import asdict, dataclass

import numpy as np

from monocap import skeleton
from monocap.detect import blazepose as bp
from monocap.detect import face as fc
from monocap.detect import hands as hd
from monocap.detect import measure as ms
from monocap.detect.geometry import Roi, ray_rotation, roi_iou
from monocap.detect.networks import DefaultNetworks, run
from monocap.detect.record import (
    K_HAND,
    P_HAND,
    SOURCE_DETECTOR,
    SOURCE_NONE,
    SOURCE_TRACKED,
    FaceResult,
    FrameDetection,
    PartResult,
    roi_array,
    roi_or_none,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectSettings:
    """Thresholds (probabilities) and tracking options; fingerprinted for resume."""

    min_detection: float = 0.3  # person detector score (the landmark network then confirms)
    min_body: float = 0.5  # pose landmark network's presence flag
    min_hand: float = 0.5  # hand network's presence score
    min_face: float = 0.5  # face network's presence score
    min_wrist_visibility: float = 0.1  # below it the hand is not looked for (MediaPipe's)
    track_iou: float = 0.4  # previous hand region kept while it overlaps the re-crop this much
    recrop_when_tracking: bool = False  # False: a tracked hand skips the re-crop network
    recheck_every: int = 30  # run the detector every N tracked frames to count people; 0: never
    flip_right_hand: bool = True  # mirror the right hand for a left-hand network (the paper's)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrackState:
    """What the previous frame leaves for this one (read back from its record)."""

    body: Roi | None = None
    L_hand: Roi | None = None
    R_hand: Roi | None = None
    face: Roi | None = None
    age: int = 0

    @staticmethod
    def from_record(prev: dict[str, np.ndarray] | None) -> TrackState:
        if prev is None:
            return TrackState()
        return TrackState(
            body=roi_or_none(prev.get("track_body_roi")),
            L_hand=roi_or_none(prev.get("track_L_hand_roi")),
            R_hand=roi_or_none(prev.get("track_R_hand_roi")),
            face=roi_or_none(prev.get("track_face_roi")),
            age=int(prev.get("track_age", 0)),
        )


def _detect_people(nets: DefaultNetworks, image: np.ndarray, s: DetectSettings) -> list:
    tensor, m = bp.detector_input(image)
    boxes, scores = run(nets.pose_detector, "pose_detector", tensor)
    return bp.decode_detections(boxes, scores, m, s.min_detection)


def _pose(nets: DefaultNetworks, image: np.ndarray, roi: Roi) -> bp.PoseLandmarks:
    tensor, m = bp.landmark_input(image, roi)
    lm, flag, hm, world = run(nets.pose_landmarks, "pose_landmarks", tensor)
    return bp.decode_landmarks(lm, flag, hm, world, m, roi)


def _body_result(pl: bp.PoseLandmarks, roi: Roi, k: np.ndarray) -> tuple[PartResult, np.ndarray]:
    conf33 = pl.visibility[:33]
    rot = ray_rotation(roi.cx, roi.cy, k)
    world = (pl.world.astype(np.float64) @ rot.T).astype(np.float32)
    xy, conf = ms.body_keypoints(pl.xy[:33], conf33)
    direction, dir_conf = ms.part_directions(ms.body_world(world), conf, ms.BODY_PARTS)
    direction = ms.onto_interpretation_planes(direction, xy, conf, ms.BODY_PARTS, k)
    affine = ms.map_to_image(roi)
    map_xy = ms.to_map(affine, xy)
    result = PartResult(
        xy=xy,
        conf=conf,
        direction=direction,
        dir_conf=dir_conf,
        S=ms.body_confidence_maps(pl.heatmap, map_xy, conf),
        L=ms.orientation_fields(map_xy, direction, dir_conf, ms.BODY_PARTS),
        map_to_image=affine,
        roi=roi,
        presence=pl.score,
        next_roi=bp.roi_from_landmarks(pl.xy),
    )
    return result, world


def _contains(roi: Roi, point: np.ndarray) -> bool:
    """Whether an image point lies inside a rotated region."""
    c, s = np.cos(roi.angle), np.sin(roi.angle)
    d = np.asarray(point, np.float64) - (roi.cx, roi.cy)
    u, v = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    return abs(u) <= roi.width / 2 and abs(v) <= roi.height / 2


def _recrop_roi(
    nets: DefaultNetworks, image: np.ndarray, pl: bp.PoseLandmarks, side: str
) -> Roi | None:
    """The hand region from the pose's wrist, pinky and index, refined by the re-crop net."""
    w, pinky, index = hd.POSE_HAND_LANDMARKS[side]
    search = hd.roi_from_pose(pl.xy[w], pl.xy[pinky], pl.xy[index])
    if search.width < 2:
        return None
    tensor, m = hd.recrop_input(image, search)
    return hd.decode_recrop(run(nets.hand_recrop, "hand_recrop", tensor)[0], m)


def _hand_at(nets: DefaultNetworks, image: np.ndarray, roi: Roi, flip: bool) -> hd.HandLandmarks:
    tensor, m = hd.landmark_input(image, roi, flip)
    lm, flag, handed, world = run(nets.hand_landmarks, "hand_landmarks", tensor)
    return hd.decode_landmarks(lm, flag, handed, world, m, roi, flip)


def _hand(
    nets: DefaultNetworks,
    image: np.ndarray,
    pl: bp.PoseLandmarks,
    side: str,
    previous: Roi | None,
    k: np.ndarray,
    s: DetectSettings,
) -> PartResult:
    wrist = pl.xy[hd.POSE_HAND_LANDMARKS[side][0]]
    if pl.visibility[hd.POSE_HAND_LANDMARKS[side][0]] < s.min_wrist_visibility:
        return PartResult.missing(K_HAND, P_HAND)
    roi = previous
    if roi is not None and not (s.recrop_when_tracking or _contains(roi, wrist)):
        roi = None  # the pose's wrist left the tracked region: find the hand again
    recrop = None
    if roi is None or s.recrop_when_tracking:
        recrop = _recrop_roi(nets, image, pl, side)
        if recrop is None:
            return PartResult.missing(K_HAND, P_HAND)
        roi = roi if roi is not None and roi_iou(roi, recrop) >= s.track_iou else recrop
    flip = s.flip_right_hand and side == "R"
    hl = _hand_at(nets, image, roi, flip)
    if hl.score < s.min_hand and recrop is None:
        # Lost from the tracked region: look once more where the pose says the hand is.
        recrop = _recrop_roi(nets, image, pl, side)
        if recrop is not None:
            roi, hl = recrop, _hand_at(nets, image, recrop, flip)
    if hl.score < s.min_hand:
        return PartResult.missing(K_HAND, P_HAND, presence=hl.score)
    conf = np.full(K_HAND, hl.score, np.float32)  # the network gives one score per hand
    rot = ray_rotation(roi.cx, roi.cy, k)
    direction, dir_conf = ms.part_directions(hl.world @ rot.T, conf, ms.HAND_PARTS)
    direction = ms.onto_interpretation_planes(direction, hl.xy, conf, ms.HAND_PARTS, k)
    affine = ms.map_to_image(roi)
    map_xy = ms.to_map(affine, hl.xy)
    return PartResult(
        xy=hl.xy,
        conf=conf,
        direction=direction,
        dir_conf=dir_conf,
        S=ms.gaussian_maps(map_xy, conf),
        L=ms.orientation_fields(map_xy, direction, dir_conf, ms.HAND_PARTS),
        map_to_image=affine,
        roi=roi,
        presence=hl.score,
        next_roi=hd.roi_from_landmarks(hl.xy),
    )


def _face_at(nets: DefaultNetworks, image: np.ndarray, roi: Roi) -> fc.FaceMesh:
    tensor, m = fc.landmark_input(image, roi)
    mesh, flag = run(nets.face_landmarks, "face_landmarks", tensor)
    return fc.decode_landmarks(mesh, flag, m)


def _face(
    nets: DefaultNetworks,
    image: np.ndarray,
    pl: bp.PoseLandmarks,
    previous: Roi | None,
    s: DetectSettings,
) -> FaceResult:
    from_pose = fc.roi_from_pose(pl.xy[:33]) if pl.visibility[0] >= s.min_face else None
    tried = [r for r in (previous, from_pose) if r is not None]
    best = None
    for roi in tried:
        mesh = _face_at(nets, image, roi)
        if best is None or mesh.score > best[1].score:
            best = (roi, mesh)
        if mesh.score >= s.min_face:
            break
    if best is None or best[1].score < s.min_face:
        return FaceResult.missing(presence=0.0 if best is None else best[1].score)
    roi, mesh = best
    xy = mesh.xy[skeleton.FACE_MESH_INDEX]
    conf = np.full(len(xy), mesh.score, np.float32)
    return FaceResult(xy, conf, mesh.xy, roi, mesh.score, fc.roi_from_mesh(mesh.xy))


@dataclass(frozen=True)
class BodyFound:
    """The first half of a frame's detection: where the body is (the pose chain).

    ``pose`` is None when no body was confirmed (the frame is then empty); ``people`` is -1
    when the detector did not run; ``age`` counts frames since the detector placed the region.
    """

    pose: bp.PoseLandmarks | None
    roi: Roi | None
    source: int
    people: int
    age: int

    def next_state(self) -> tuple[Roi | None, int]:
        """The body region and age the next frame starts from, exactly as its record stores
        them (float32 region, read back), so a look-ahead sees what a resumed run sees."""
        if self.pose is None:
            return None, 0
        nxt = roi_or_none(roi_array(bp.roi_from_landmarks(self.pose.xy)))
        return nxt, int(np.int32(self.age))


def find_body(
    nets: DefaultNetworks, image: np.ndarray, body: Roi | None, age: int, s: DetectSettings
) -> BodyFound:
    """Locate the body in ``image`` (BGR uint8 ``(H, W, 3)``) from the previous frame's body
    region ``body`` (None: not tracked) and its detector ``age``; depends on nothing else,
    so the next frame's can run while this frame's hands and face are measured."""
    people = -1  # -1: the detector did not run on this frame, so nobody was counted
    roi, source, age = body, SOURCE_TRACKED, age + 1
    if roi is None or (s.recheck_every > 0 and age >= s.recheck_every):
        found = _detect_people(nets, image, s)
        people, age = len(found), 0
        if roi is None:
            if not found:
                return BodyFound(None, None, SOURCE_NONE, 0, 0)
            roi, source = bp.roi_from_detection(found[0]), SOURCE_DETECTOR
        elif len(found) > 1:
            log.info("%d people in view; keeping the tracked one", len(found))
    pl = _pose(nets, image, roi)
    if pl.score < s.min_body and source == SOURCE_TRACKED:
        log.debug("body lost (score %.2f); running the detector", pl.score)
        found = _detect_people(nets, image, s)
        people, age = len(found), 0
        if found:
            roi, source = bp.roi_from_detection(found[0]), SOURCE_DETECTOR
            pl = _pose(nets, image, roi)
    if pl.score < s.min_body:
        return BodyFound(None, None, SOURCE_NONE, people, 0)
    return BodyFound(pl, roi, source, people, age)


def detect_parts(
    nets: DefaultNetworks,
    image: np.ndarray,
    k: np.ndarray,
    state: TrackState,
    found: BodyFound,
    s: DetectSettings,
    pool: Executor | None = None,
) -> FrameDetection:
    """The second half: hands, face, feet and the body's maps, given :func:`find_body`'s
    result for this frame and the previous frame's ``state`` (hand and face regions)."""
    if found.pose is None:
        return FrameDetection.empty(people=found.people)
    pl, roi = found.pose, found.roi
    jobs = [
        (_hand, (nets, image, pl, "L", state.L_hand, k, s)),
        (_hand, (nets, image, pl, "R", state.R_hand, k, s)),
        (_face, (nets, image, pl, state.face, s)),
    ]
    if pool is None:
        left, right, face = (fn(*args) for fn, args in jobs)
    else:
        futures = [pool.submit(fn, *args) for fn, args in jobs]
    body, world33 = _body_result(pl, roi, k)
    if pool is not None:
        left, right, face = (f.result() for f in futures)
    conf33 = pl.visibility[:33]
    feet_xy, feet_conf = ms.feet_keypoints(pl.xy[:33], conf33)
    return FrameDetection(
        presence=pl.score,
        source=found.source,
        people=found.people,
        body=body,
        L_hand=left,
        R_hand=right,
        face=face,
        feet_xy=feet_xy,
        feet_conf=feet_conf,
        body_landmarks=pl.xy[:33].copy(),
        body_landmarks_conf=conf33.astype(np.float32),
        body_world=world33,
        track_age=found.age,
    )


def detect_frame(
    nets: DefaultNetworks,
    image: np.ndarray,
    k: np.ndarray,
    state: TrackState,
    s: DetectSettings,
    pool: Executor | None = None,
) -> FrameDetection:
    """Detect the target person in ``image`` (BGR uint8 ``(H, W, 3)``) given the previous
    frame's ``state`` and the camera matrix ``k (3, 3)``.

    With a ``pool``, both hands and the face (independent once the pose is known) run in
    its threads at the same time; the results are the same either way.
    """
    found = find_body(nets, image, state.body, state.age, s)
    return detect_parts(nets, image, k, state, found, s, pool)
