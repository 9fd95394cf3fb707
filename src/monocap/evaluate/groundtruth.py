"""Ground truth in one layout, read from ``gt.npz``, COCO-WholeBody JSON or a joints npz.

Every reader returns a :class:`GroundTruth` over the *standard layout*: the keypoint groups
of the fit stage (body 18, L_hand 21, R_hand 21, L_foot 3, R_foot 3, face 30; K = 96) with
qualified names ``group/name`` (``body/R_knee``, ``L_hand/L_index2``, ``face/nose_tip``),
so any source scores against any stage. Points a source does not give are invalid.
Formats are documented in docs/eval.md.
"""

from __future__ import annotations

import json
import logging
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monocap import skeleton
from monocap.errors import BadGroundTruth, SourceNotFound
from monocap.io.npz import read_npz, write_json_atomic, write_npz
from monocap.io.sources import natural_key

log = logging.getLogger(__name__)

GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("body", skeleton.BODY_KEYPOINTS),
    ("L_hand", skeleton.hand_keypoint_names("L")),
    ("R_hand", skeleton.hand_keypoint_names("R")),
    ("L_foot", skeleton.FOOT_KEYPOINTS),
    ("R_foot", skeleton.FOOT_KEYPOINTS),
    ("face", skeleton.FACE_KEYPOINTS),
)
NAMES: tuple[str, ...] = tuple(f"{g}/{n}" for g, names in GROUPS for n in names)
INDEX: dict[str, int] = {n: i for i, n in enumerate(NAMES)}
SLICES: dict[str, slice] = {}
_start = 0
for _g, _names in GROUPS:
    SLICES[_g] = slice(_start, _start + len(_names))
    _start += len(_names)
K_STANDARD = len(NAMES)


KEYPOINT_DEFS = ("model", "detector")


@dataclass(frozen=True)
class GroundTruth:
    """``frames (F,) int64`` source frame indices; ``points_3d (F, K, 3)`` metres, camera
    coordinates, and ``points_2d (F, K, 2)`` pixels, in the standard layout (NaN where
    unknown); ``valid_3d`` / ``valid_2d (F, K) bool``; ``source`` says which reader."""

    frames: np.ndarray
    points_3d: np.ndarray
    points_2d: np.ndarray
    valid_3d: np.ndarray
    valid_2d: np.ndarray
    source: str
    camera: np.ndarray | None = None  # (4,) fx, fy, cx, cy when known
    visible: np.ndarray | None = None  # (F, K) bool: in the image and not occluded, if known
    # Whose definitions of the body and foot points: "model" (the body model's keypoints,
    # as monocap synth writes), or "detector" (the default detector's, e.g. its detections
    # triangulated over calibrated views, and people's labels as in COCO, which it learnt):
    # scored against the points fit compared.
    keypoint_defs: str = "model"

    @property
    def has_3d(self) -> bool:
        return bool(self.valid_3d.any())

    @property
    def has_2d(self) -> bool:
        return bool(self.valid_2d.any())


@dataclass(frozen=True)
class People:
    """Every annotated person of one image: ``ids (P,)`` annotation ids, ``points (P, K, 2)``
    pixels (standard layout, NaN unlabelled), ``flags (P, K)`` COCO visibility (0, 1, 2),
    ``boxes (P, 4)`` pixels x0, y0, x1, y1."""

    ids: np.ndarray
    points: np.ndarray
    flags: np.ndarray
    boxes: np.ndarray


def points_box(points: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Box ``(4,)`` of the valid points ``(n, 2)``; NaN when none is valid."""
    p = points[valid & np.isfinite(points).all(axis=-1)]
    if len(p) == 0:
        return np.full(4, np.nan)
    return np.concatenate([p.min(axis=0), p.max(axis=0)])


def standard_from_groups(
    points: np.ndarray, groups: Iterable[str], starts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Scatter ``points (..., K', D)`` stacked by ``groups`` / ``starts (G + 1,)`` into the
    standard layout: ``(..., K, D)`` (NaN where absent) and ``(..., K) bool`` present."""
    points = np.asarray(points, dtype=np.float64)
    out = np.full(points.shape[:-2] + (K_STANDARD, points.shape[-1]), np.nan)
    have = np.zeros(points.shape[:-2] + (K_STANDARD,), dtype=bool)
    starts = np.asarray(starts, dtype=np.int64)
    for i, g in enumerate(groups):
        g = str(g)
        if g not in SLICES:
            continue
        sl = SLICES[g]
        n = min(int(starts[i + 1] - starts[i]), sl.stop - sl.start)
        out[..., sl.start : sl.start + n, :] = points[..., starts[i] : starts[i] + n, :]
        have[..., sl.start : sl.start + n] = True
    return out, have


# ---------------------------------------------------------------------------- gt.npz
def write_gt(out: Path, gt: dict[str, np.ndarray]) -> None:
    """``OUT/gt.npz`` and ``OUT/camera.json`` (for ``monocap detect --intrinsics``)."""
    write_npz(Path(out) / "gt.npz", gt)
    fx, fy, cx, cy = (float(v) for v in gt["camera"])
    write_json_atomic(Path(out) / "camera.json", {"fx": fx, "fy": fy, "cx": cx, "cy": cy})


def write_frames(out: Path, frames: Iterable[np.ndarray], fmt: str, fps: float, count: int) -> Path:
    """Write RGB ``(H, W, 3) uint8`` frames as ``OUT/frames/NNNNNN.png`` (or ``.jpg``,
    quality 95) or ``OUT/video.mp4``."""
    out = Path(out)
    if fmt in ("png", "jpg"):
        folder = out / "frames"
        folder.mkdir(parents=True, exist_ok=True)
        params = [cv2.IMWRITE_JPEG_QUALITY, 95] if fmt == "jpg" else []
        for f, img in enumerate(frames):
            ok, data = cv2.imencode(f".{fmt}", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), params)
            if not ok:
                raise OSError(f"{fmt.upper()} encoding failed for frame {f}")
            (folder / f"{f:06d}.{fmt}").write_bytes(data.tobytes())
        return folder
    path = out / "video.mp4"
    writer = None
    try:
        for img in frames:
            if writer is None:
                h, w = img.shape[:2]
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
                if not writer.isOpened():
                    raise OSError(f"OpenCV cannot write MP4 video {path}")
            writer.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    finally:
        if writer is not None:
            writer.release()
    log.info("wrote %d frames to %s", count, path)
    return path


def read_gt_npz(path: Path) -> GroundTruth:
    """A ``gt.npz`` written by ``monocap synth`` (its keypoints must be in the standard layout)."""
    try:
        d = read_npz(path)
        groups = [str(g) for g in d["keypoint_groups"]]
        _check_layout(d, groups)
        p3, have = standard_from_groups(d["keypoints"], groups, d["keypoint_starts"])
        p2, _ = standard_from_groups(d["keypoints_2d"], groups, d["keypoint_starts"])
        frames = np.asarray(d["frames"], np.int64)
        in_image = (
            standard_from_groups(
                d["in_image"][..., None].astype(float), groups, d["keypoint_starts"]
            )[0][..., 0]
            > 0.5
        )
        camera = np.asarray(d["camera"], np.float64)
        visible = None
        if "visible" in d:
            visible = (
                standard_from_groups(
                    d["visible"][..., None].astype(float), groups, d["keypoint_starts"]
                )[0][..., 0]
                > 0.5
            )
    except (KeyError, ValueError, OSError, IndexError, zipfile.BadZipFile) as err:
        raise BadGroundTruth(f"{path}: not a monocap gt.npz ({err})") from err
    valid3 = have & np.isfinite(p3).all(axis=-1)
    vis = None if visible is None else visible & valid3
    return GroundTruth(frames, p3, p2, valid3, valid3 & in_image, "gt.npz", camera, vis)


def _check_layout(d: dict[str, np.ndarray], groups: list[str]) -> None:
    """ValueError unless a gt.npz's points are floats laid out as ``keypoint_starts`` says."""
    for key in ("keypoints", "keypoints_2d", "camera"):
        if d[key].dtype.kind != "f":
            raise ValueError(f"{key} must be floating point, not {d[key].dtype}")
    starts = d["keypoint_starts"]
    n_k = d["keypoints"].shape[1] if d["keypoints"].ndim == 3 else -1
    if (
        starts.dtype.kind not in "iu"
        or starts.shape != (len(groups) + 1,)
        or starts[0] != 0
        or np.any(np.diff(starts) < 0)
        or starts[-1] != n_k
    ):
        raise ValueError(f"keypoint_starts {starts.tolist()} do not cut the {n_k} keypoints")


# ------------------------------------------------------------------------ joints npz
def read_joints_npz(path: Path) -> GroundTruth:
    """A simple npz of 3D joints: ``joints (F, K, 3)`` camera coordinates, ``names (K,)``
    (standard names, or bare body names such as ``R_knee``), optional ``frames (F,)``,
    ``valid (F, K) bool``, ``unit`` (``"m"`` default, or ``"mm"``) and ``keypoint_defs``
    (``"model"`` default, or ``"detector"``: :class:`GroundTruth`)."""
    try:
        d = read_npz(path)
        joints = np.asarray(d["joints"], np.float64)
        names = [str(n) for n in d["names"]]
    except (KeyError, ValueError, OSError, zipfile.BadZipFile) as err:
        raise BadGroundTruth(
            f"{path}: a joints npz needs 'joints' (F, K, 3) and 'names' (K,) ({err})"
        ) from err
    if joints.ndim != 3 or joints.shape[2] != 3 or joints.shape[1] != len(names):
        raise BadGroundTruth(f"{path}: 'joints' must be (F, {len(names)}, 3), not {joints.shape}")
    n_f = joints.shape[0]
    unit = str(d["unit"]) if "unit" in d else "m"
    if unit not in ("m", "mm"):
        raise BadGroundTruth(f"{path}: 'unit' must be 'm' or 'mm', not {unit!r}")
    if unit == "mm":
        joints = joints / 1000.0
    defs = str(d["keypoint_defs"]) if "keypoint_defs" in d else "model"
    if defs not in KEYPOINT_DEFS:
        raise BadGroundTruth(f"{path}: 'keypoint_defs' must be 'model' or 'detector', not {defs!r}")
    frames = np.asarray(d["frames"], np.int64) if "frames" in d else np.arange(n_f)
    valid = np.asarray(d["valid"], bool) if "valid" in d else np.ones(joints.shape[:2], bool)
    if frames.shape != (n_f,) or valid.shape != joints.shape[:2]:
        raise BadGroundTruth(f"{path}: 'frames' must be ({n_f},) and 'valid' ({n_f}, K)")
    p3 = np.full((n_f, K_STANDARD, 3), np.nan)
    ok = np.zeros((n_f, K_STANDARD), bool)
    unknown = []
    for k, name in enumerate(names):
        target = INDEX.get(name, INDEX.get(f"body/{name}"))
        if target is None:
            unknown.append(name)
            continue
        p3[:, target] = joints[:, k]
        ok[:, target] = valid[:, k] & np.isfinite(joints[:, k]).all(axis=-1)
    if unknown:
        log.warning(
            "%s: ignoring %d joints with names outside the standard layout: %s",
            path,
            len(unknown),
            ", ".join(unknown[:8]),
        )
    if not ok.any():
        raise BadGroundTruth(
            f"{path}: no joint name matches the standard layout (docs/eval.md lists the names)"
        )
    return GroundTruth(
        frames,
        p3,
        np.full((n_f, K_STANDARD, 2), np.nan),
        ok,
        np.zeros_like(ok),
        "joints-npz",
        keypoint_defs=defs,
    )


# ------------------------------------------------------------------- COCO-WholeBody
# COCO body order: nose, L/R eye, L/R ear, L/R shoulder, elbow, wrist, hip, knee, ankle.
COCO_BODY_TO_STANDARD: tuple[str, ...] = (
    "nose",
    "L_eye",
    "R_eye",
    "L_ear",
    "R_ear",
    "L_shoulder",
    "R_shoulder",
    "L_elbow",
    "R_elbow",
    "L_wrist",
    "R_wrist",
    "L_hip",
    "R_hip",
    "L_knee",
    "R_knee",
    "L_ankle",
    "R_ankle",
)
COCO_FOOT_TO_STANDARD: tuple[str, ...] = (
    "L_foot/big_toe",
    "L_foot/small_toe",
    "L_foot/heel",
    "R_foot/big_toe",
    "R_foot/small_toe",
    "R_foot/heel",
)


def _triplets(ann: dict, key: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(n, 2)`` and COCO visibility flags ``(n,)``: 0 unlabelled, 1 labelled but
    hidden, 2 visible."""
    vals = np.asarray(ann.get(key, [0.0] * (3 * n)), dtype=np.float64).reshape(-1, 3)
    if vals.shape[0] != n:
        raise BadGroundTruth(f"annotation field {key!r} has {vals.shape[0]} points, not {n}")
    return vals[:, :2], vals[:, 2]


def coco_annotation_to_standard(ann: dict) -> tuple[np.ndarray, np.ndarray]:
    """One COCO-WholeBody person: ``(K, 2)`` pixels and ``(K,)`` COCO visibility flags
    (0 unlabelled, 1 hidden, 2 visible; the least of a mark's sources), standard layout."""
    xy = np.full((K_STANDARD, 2), np.nan)
    flag = np.zeros(K_STANDARD)

    def put(name: str, p: np.ndarray, v: float) -> None:
        xy[INDEX[name]], flag[INDEX[name]] = p, v

    body, body_v = _triplets(ann, "keypoints", 17)
    for k, name in enumerate(COCO_BODY_TO_STANDARD):
        put(f"body/{name}", body[k], body_v[k])
    # COCO has no neck: the midpoint of the shoulders, as OpenPose defines it.
    sh = [COCO_BODY_TO_STANDARD.index(s) for s in ("R_shoulder", "L_shoulder")]
    put("body/neck", body[sh].mean(axis=0), float(body_v[sh].min()))
    foot, foot_v = _triplets(ann, "foot_kpts", 6)
    for k, name in enumerate(COCO_FOOT_TO_STANDARD):
        put(name, foot[k], foot_v[k])
    for key, side in (("lefthand_kpts", "L"), ("righthand_kpts", "R")):
        hand, hand_v = _triplets(ann, key, 21)
        for k, name in enumerate(skeleton.hand_keypoint_names(side)):
            put(f"{side}_hand/{name}", hand[k], hand_v[k])
    face, face_v = _triplets(ann, "face_kpts", 68)
    for name, ids in skeleton.FACE_FROM_IBUG68.items():
        put(f"face/{name}", face[list(ids)].mean(axis=0), float(face_v[list(ids)].min()))
    xy[flag <= 0] = np.nan
    return xy, flag


def read_coco_wholebody(path: Path) -> GroundTruth:
    """COCO-WholeBody JSON: frame ``i`` is the i-th image in natural order of ``file_name``;
    of several people in an image, the one with the most labelled points is kept (``eval``
    then picks the captured person by box overlap: :func:`read_coco_people`)."""
    people = read_coco_people(path)
    n_f = len(people)
    p2 = np.full((n_f, K_STANDARD, 2), np.nan)
    flags = np.zeros((n_f, K_STANDARD))
    for f, ppl in enumerate(people):
        if len(ppl.ids):
            most = int(np.argmax((ppl.flags > 0).sum(axis=1)))
            p2[f], flags[f] = ppl.points[most], ppl.flags[most]
    ok = flags > 0
    return GroundTruth(
        np.arange(n_f, dtype=np.int64),
        np.full((n_f, K_STANDARD, 3), np.nan),
        p2,
        np.zeros_like(ok),
        ok,
        "coco-wholebody",
        visible=flags >= 2,
        keypoint_defs="detector",  # people's labels of the joints, as the detector was taught
    )


def read_coco_people(path: Path) -> list:
    """Every annotated person of each image of a COCO-WholeBody JSON, images in natural
    order of ``file_name``: one :class:`People` per image (an
    annotation's box is its ``bbox`` [x, y, w, h] when given, else its labelled points')."""
    try:
        d = json.loads(Path(path).read_text())
        images = sorted(d["images"], key=lambda im: natural_key(str(im["file_name"])))
        anns = d["annotations"]
        position = {im["id"]: i for i, im in enumerate(images)}
        if not isinstance(anns, list) or not all(isinstance(a, dict) for a in anns):
            raise TypeError("annotations must be a list of objects")
    except (OSError, ValueError, KeyError, TypeError, RecursionError) as err:
        raise BadGroundTruth(f"{path}: not a COCO-WholeBody JSON file ({err})") from err
    per_image: list[list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]] = [[] for _ in images]
    for n, ann in enumerate(anns):
        f = position.get(ann.get("image_id"))
        if f is None:
            continue
        xy, flag = coco_annotation_to_standard(ann)
        try:
            x, y, w, h = (float(v) for v in ann["bbox"])
            box = np.array([x, y, x + w, y + h])
        except (KeyError, TypeError, ValueError):
            box = points_box(xy, flag > 0)
        per_image[f].append((int(ann.get("id", n)), xy, flag, box))
    out = []
    for rows in per_image:
        if rows:
            ids, xy, flag, box = (np.asarray(v) for v in zip(*rows, strict=True))
        else:
            ids, xy = np.zeros(0, np.int64), np.zeros((0, K_STANDARD, 2))
            flag, box = np.zeros((0, K_STANDARD)), np.zeros((0, 4))
        out.append(
            People(ids, xy.astype(np.float64), flag.astype(np.float64), box.astype(np.float64))
        )
    return out


def load_ground_truth(path: Path) -> GroundTruth:
    """Read any supported ground truth: a synth folder or its ``gt.npz``, a joints npz, or a
    COCO-WholeBody ``.json``. BadGroundTruth for anything malformed, whatever the reader
    tripped on (every array is checked against the frame count, see :func:`check_truth`)."""
    path = Path(path)
    if path.is_dir():
        path = path / "gt.npz"
    if not path.is_file():
        raise SourceNotFound(f"ground truth not found: {path}")
    try:
        truth = _read_any(path)
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError) as err:
        raise BadGroundTruth(
            f"{path}: malformed ground truth ({type(err).__name__}: {err})"
        ) from err
    check_truth(truth, path)
    return truth


def _read_any(path: Path) -> GroundTruth:
    if path.suffix.lower() == ".json":
        return read_coco_wholebody(path)
    try:
        fields = read_npz(path, ("kind",))
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise BadGroundTruth(f"{path}: cannot read ({err})") from err
    if "kind" in fields:
        return read_gt_npz(path)
    return read_joints_npz(path)


def check_truth(truth: GroundTruth, path: Path) -> None:
    """BadGroundTruth unless every array has the frame count F and the documented shape."""
    if np.ndim(truth.frames) != 1:
        raise BadGroundTruth(f"{path}: frames must be a list of frame indices")
    n_f = len(truth.frames)
    want = {
        "frames": (truth.frames, (n_f,)),
        "points_3d": (truth.points_3d, (n_f, K_STANDARD, 3)),
        "points_2d": (truth.points_2d, (n_f, K_STANDARD, 2)),
        "valid_3d": (truth.valid_3d, (n_f, K_STANDARD)),
        "valid_2d": (truth.valid_2d, (n_f, K_STANDARD)),
    }
    if truth.visible is not None:
        want["visible"] = (truth.visible, (n_f, K_STANDARD))
    for name, (arr, shape) in want.items():
        if np.shape(arr) != shape:
            raise BadGroundTruth(
                f"{path}: {name} has shape {np.shape(arr)}, expected {shape} ({n_f} frames)"
            )
    if n_f == 0:
        raise BadGroundTruth(f"{path}: holds no frames")
    if truth.frames.min() < 0 or len(np.unique(truth.frames)) != n_f:
        raise BadGroundTruth(f"{path}: frame indices must be distinct and >= 0")
    cam = truth.camera
    if cam is not None and (
        np.shape(cam) != (4,) or not np.all(np.abs(cam) < 1e7) or not np.all(cam[:2] > 0)
    ):
        raise BadGroundTruth(f"{path}: camera must be fx, fy > 0 and cx, cy, all below 1e7 px")
    if not (truth.valid_3d.any() or truth.valid_2d.any()):
        raise BadGroundTruth(f"{path}: holds no usable point (all unlabelled, NaN or inf)")
    # Beyond these a point is no measurement of a person in front of a camera.
    far_3d = np.abs(np.where(truth.valid_3d[..., None], truth.points_3d, 0.0)).max() > 1e4
    far_2d = np.abs(np.where(truth.valid_2d[..., None], truth.points_2d, 0.0)).max() > 1e7
    if far_3d or far_2d:
        raise BadGroundTruth(
            f"{path}: points out of range (3D beyond 10 km or 2D beyond 1e7 pixels)"
        )
