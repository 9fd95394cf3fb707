"""Pick the default model's keypoints on Anny's mesh by geometry (used by build_body_model).

All positions here are in Anny's frame: x = subject's left, y = back (the face looks at -y),
z = up, metres. Each keypoint becomes a fixed combination of vertices or joint heads:

- body (COCO-18 order): nose = the most frontal head vertex between eye and mouth level;
  neck = midpoint of the two shoulder joints (how OpenPose defines its neck); shoulders,
  elbows, wrists, hips, knees, ankles = heads of upperarm01, lowerarm01, wrist, upperleg01,
  lowerleg01, foot (hips are the joint centres: detectors' hip points sit a little lateral
  and below, a known bias); eyes = the most frontal vertex of each eyeball (the pupil);
  ears = the mean of the 5 most lateral head vertices in a band from 4 cm below eye level
  to eye level (the tragus/concha region the detectors mark).
- hands (wrist, then thumb CMC MCP IP tip, then MCP PIP DIP tip per finger): heads of wrist,
  finger1-1..3 and finger{2..5}-1..3; tips = the vertex of the last phalanx farthest along it.
- feet: big toe = mean of the most frontal vertices of toe1-2 and toe2-3 (BlazePose's
  "foot index", which the detector reports as the big toe), small toe = most frontal
  vertex of toe5-3,
  heel = mean of the two most posterior foot vertices within 1.5 cm of the sole.
- face (skeleton.FACE_KEYPOINTS): brows from the ARKit brow targets (inner = most moved by
  browInnerUp, outer = most moved by browOuterUp, three points between along the brow);
  eye corners = the extreme skin vertices that touch the eyeball's front half, upper lid =
  most moved by eyeBlink, lower lid = most moved by eyeSquint below the eye; the nose
  and lip points from the midline profile (tip, subnasale, lip peaks, the mouth seam, chin);
  mouth corners = most moved by mouthSmile; nostrils = most moved by noseSneer near the base.
"""

from __future__ import annotations

import numpy as np

from monocap import skeleton
from monocap.body.model import KeypointGroup


def _group(names, vertex_terms, joint_terms) -> KeypointGroup:
    """vertex_terms / joint_terms: lists of (keypoint index, index, weight)."""

    def arr(terms, col, dtype):
        return np.array([t[col] for t in terms], dtype=dtype)

    return KeypointGroup(
        names=tuple(names),
        vertex_kp=arr(vertex_terms, 0, np.int64),
        vertex_index=arr(vertex_terms, 1, np.int64),
        vertex_weight=arr(vertex_terms, 2, np.float64),
        joint_kp=arr(joint_terms, 0, np.int64),
        joint_index=arr(joint_terms, 1, np.int64),
        joint_weight=arr(joint_terms, 2, np.float64),
    )


class _Picker:
    def __init__(self, verts, heads, names, skin_i, skin_w, expr, labels):
        self.v, self.h, self.names = verts, heads, list(names)
        self.dominant = skin_i[np.arange(len(verts)), np.argmax(skin_w, axis=1)]
        self.expr = {k: np.linalg.norm(expr[i], axis=1) for i, k in enumerate(labels)}

    def j(self, name: str) -> int:
        return self.names.index(name)

    def on(self, bone: str) -> np.ndarray:
        return np.flatnonzero(self.dominant == self.j(bone))

    def moved(self, target: str, side: str) -> np.ndarray:
        """Displacement of an ARKit target, choosing the Left/Right name by where it acts."""
        left, right = self.expr[target + "Left"], self.expr[target + "Right"]
        mean_x = (left @ self.v[:, 0]) / left.sum()
        return left if (mean_x > 0) == (side == "L") else right


def _most(verts: np.ndarray, idx: np.ndarray, score: np.ndarray) -> int:
    return int(idx[np.argmax(score[idx] if score.shape == (len(verts),) else score)])


def pick_keypoints(verts, heads, names, skin_i, skin_w, expr, labels):
    """Keypoint groups, bone tips (J, 3) (NaN where a bone's children define it) and palm
    normals (J, 3) (zero off the hands), all from the rest mesh in Anny's frame."""
    p = _Picker(verts, heads, names, skin_i, skin_w, expr, labels)
    v, h = verts, heads
    tips = np.full_like(h, np.nan)
    palmar = np.zeros_like(h)
    groups = {}
    head = p.on("head")
    eye_z = 0.5 * (h[p.j("eye.L"), 2] + h[p.j("eye.R"), 2])
    # --- body
    band = head[(v[head, 2] > eye_z - 0.07) & (v[head, 2] < eye_z - 0.01)]
    nose = int(band[np.argmin(v[band, 1])])
    assert v[nose, 1] < h[p.j("head"), 1], "the face should look at -y"
    eyes = {}
    for s in "LR":
        ball = p.on(f"eye.{s}")
        eyes[s] = int(ball[np.argmin(v[ball, 1])])
        tips[p.j(f"eye.{s}")] = v[eyes[s]]
    ears = {}
    ear_band = head[(v[head, 2] > eye_z - 0.04) & (v[head, 2] < eye_z)]
    for s, sign in (("L", 1.0), ("R", -1.0)):
        ears[s] = ear_band[np.argsort(-sign * v[ear_band, 0])[:5]]
    joint_of = {
        "shoulder": "upperarm01",
        "elbow": "lowerarm01",
        "wrist": "wrist",
        "hip": "upperleg01",
        "knee": "lowerleg01",
        "ankle": "foot",
    }
    vt, jt = [], []
    for k, name in enumerate(skeleton.BODY_KEYPOINTS):
        side, _, part = name.partition("_")
        if name == "nose":
            vt.append((k, nose, 1.0))
        elif name == "neck":
            jt += [(k, p.j("upperarm01.L"), 0.5), (k, p.j("upperarm01.R"), 0.5)]
        elif part == "eye":
            vt.append((k, eyes[side], 1.0))
        elif part == "ear":
            vt += [(k, int(i), 0.2) for i in ears[side]]
        else:
            jt.append((k, p.j(f"{joint_of[part]}.{side}"), 1.0))
    groups["body"] = _group(skeleton.BODY_KEYPOINTS, vt, jt)
    # --- hands
    for s in "LR":
        vt, jt = [(0, p.j(f"wrist.{s}"), 1.0)], []
        jt = [(0, p.j(f"wrist.{s}"), 1.0)]
        vt = []
        for f in range(5):
            chain = [f"finger{f + 1}-{i}.{s}" for i in (1, 2, 3)]
            for i, bone in enumerate(chain):
                jt.append((1 + 4 * f + i, p.j(bone), 1.0))
            last = p.on(chain[2])
            direction = h[p.j(chain[2])] - h[p.j(chain[1])]
            tip = _most(v, last, (v[last] - h[p.j(chain[2])]) @ direction)
            vt.append((4 + 4 * f, tip, 1.0))
            tips[p.j(chain[2])] = v[tip]
        groups[f"{s}_hand"] = _group(skeleton.hand_keypoint_names(s), vt, jt)
        # Palm normal: across the knuckles, signed towards the thumb's tip (palmar side).
        wrist = h[p.j(f"wrist.{s}")]
        n = np.cross(h[p.j(f"finger2-1.{s}")] - wrist, h[p.j(f"finger5-1.{s}")] - wrist)
        n /= np.linalg.norm(n)
        thumb_tip = tips[p.j(f"finger1-3.{s}")]
        n *= np.sign(n @ (thumb_tip - h[p.j(f"finger2-1.{s}")]))
        for k, name in enumerate(names):
            if name.endswith(f".{s}") and (
                name.startswith("finger")
                or name.startswith("metacarpal")
                or name.startswith("wrist")
            ):
                palmar[k] = n
    # --- feet
    for s in "LR":
        big, second, small = p.on(f"toe1-2.{s}"), p.on(f"toe2-3.{s}"), p.on(f"toe5-3.{s}")
        big_tip, small_tip = int(big[np.argmin(v[big, 1])]), int(small[np.argmin(v[small, 1])])
        second_tip = int(second[np.argmin(v[second, 1])])
        foot = p.on(f"foot.{s}")
        sole = foot[v[foot, 2] < v[foot, 2].min() + 0.015]
        heel = sole[np.argsort(-v[sole, 1])[:2]]
        # "big toe" is matched to BlazePose's foot index (docs/detect.md): the tip of the
        # foot between the big and second toe, so the mean of their tips.
        vt = [
            (0, big_tip, 0.5),
            (0, second_tip, 0.5),
            (1, small_tip, 1.0),
            (2, int(heel[0]), 0.5),
            (2, int(heel[1]), 0.5),
        ]
        for toe in range(1, 6):
            last = f"toe{toe}-{2 if toe == 1 else 3}.{s}"
            ids = p.on(last)
            tips[p.j(last)] = v[ids[np.argmin(v[ids, 1])]]
        groups[f"{s}_foot"] = _group(skeleton.FOOT_KEYPOINTS, vt, [])
    groups["face"] = _face(p, head, nose, eye_z)
    return groups, tips, palmar


def _face(p: _Picker, head: np.ndarray, nose: int, eye_z: float) -> KeypointGroup:
    v = p.v
    picks: dict[str, int] = {"nose_tip": nose}
    front = head[v[head, 1] < v[nose, 1] + 0.045]
    for s, sign in (("L", 1.0), ("R", -1.0)):
        side = front[sign * v[front, 0] > 0.004]
        inner = _most(v, side, p.expr["browInnerUp"])
        outer = _most(v, side, p.moved("browOuterUp", s))
        brow = side[
            (p.moved("browDown", s)[side] + p.expr["browInnerUp"][side])
            > 0.2 * max(p.moved("browDown", s).max(), 1e-9)
        ]
        picks[f"{s}_brow_inner"], picks[f"{s}_brow_outer"] = inner, outer
        for frac, tag in ((0.25, "mid_inner"), (0.5, "mid"), (0.75, "mid_outer")):
            target = (1 - frac) * v[inner] + frac * v[outer]
            picks[f"{s}_brow_{tag}"] = int(
                brow[np.argmin(np.linalg.norm(v[brow] - target, axis=1))]
            )
        eye = p.h[p.j(f"eye.{s}")]
        ball = p.on(f"eye.{s}")
        radius = np.linalg.norm(v[ball] - eye, axis=1).max()
        rim = head[(np.linalg.norm(v[head] - eye, axis=1) < radius + 0.002) & (v[head, 1] < eye[1])]
        picks[f"{s}_eye_inner"] = int(rim[np.argmin(sign * v[rim, 0])])
        picks[f"{s}_eye_outer"] = int(rim[np.argmax(sign * v[rim, 0])])
        # The upper lid margin moves most when blinking; the lower one when squinting.
        picks[f"{s}_eye_upper"] = _most(v, side, p.moved("eyeBlink", s))
        low = side[(v[side, 2] < eye[2]) & (np.abs(v[side, 0] - eye[0]) < 0.006)]
        picks[f"{s}_eye_lower"] = _most(v, low, p.moved("eyeSquint", s))
        picks[f"mouth_{s}"] = _most(v, side, p.moved("mouthSmile", s))
        base = side[(v[side, 2] < v[nose, 2]) & (v[side, 2] > v[nose, 2] - 0.03)]
        picks[f"{s}_nostril"] = _most(v, base, p.moved("noseSneer", s))
    # Midline profile: in 2 mm height bins, the most frontal vertex near x = 0.
    mid = front[np.abs(v[front, 0]) < 0.003]
    bins = np.floor(v[mid, 2] / 0.002).astype(int)
    prof = np.array([mid[bins == b][np.argmin(v[mid[bins == b], 1])] for b in np.unique(bins)])
    pz = v[prof, 2]
    bridge = prof[np.abs(pz - eye_z) < 0.006]
    picks["nose_bridge"] = int(bridge[np.argmax(v[bridge, 1])])  # deepest point between eyes
    below = prof[(pz < v[nose, 2] - 0.005) & (pz > v[nose, 2] - 0.025)]
    sub = int(below[np.argmax(v[below, 1])])
    picks["nose_base"] = sub
    mouth_z = 0.5 * (v[picks["mouth_L"], 2] + v[picks["mouth_R"], 2])
    upper = prof[(pz < v[sub, 2]) & (pz > mouth_z)]
    picks["lip_upper_outer"] = int(upper[np.argmin(v[upper, 1])])
    jaw = p.expr["jawOpen"]
    seam = prof[np.abs(pz - mouth_z) < 0.008]
    opens = jaw[seam] >= 0.5 * jaw[seam].max()
    still, moving = seam[~opens], seam[opens]
    picks["lip_upper_inner"] = int(still[np.argmin(v[still, 2])])
    picks["lip_lower_inner"] = int(moving[np.argmax(v[moving, 2])])
    lower = prof[(pz < v[picks["lip_lower_inner"], 2]) & (pz > mouth_z - 0.025)]
    picks["lip_lower_outer"] = int(lower[np.argmin(v[lower, 1])])
    # Chin: the lowest profile point still about as frontal as the chin's front (where it
    # turns under, which is where a frontal face detector puts it).
    chin_front = prof[(pz < v[picks["lip_lower_outer"], 2] - 0.012)]
    limit = v[chin_front, 1].min() + 0.004
    chin = chin_front[v[chin_front, 1] <= limit]
    picks["chin"] = int(chin[np.argmin(v[chin, 2])])
    vt = [(k, picks[name], 1.0) for k, name in enumerate(skeleton.FACE_KEYPOINTS)]
    return _group(skeleton.FACE_KEYPOINTS, vt, [])


def segment_tips(heads: np.ndarray, parents: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """The point each bone points to: given tips, else its children's mean head, else the
    continuation of its parent's direction (leaves)."""
    out = np.array(tips, dtype=np.float64)
    for j in range(len(heads)):
        if not np.isnan(out[j, 0]):
            continue
        kids = np.flatnonzero(parents == j)
        if len(kids):
            out[j] = heads[kids].mean(axis=0)
        else:
            out[j] = heads[j] + (heads[j] - heads[parents[j]])
    return out
