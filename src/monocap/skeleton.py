"""Keypoint and part definitions shared by detect, the body model and fit.

Names the K keypoints of each group and the P parts (parent, child) that carry a Part
Orientation Field. The body follows the paper's body network (OpenPose COCO-18, 17 parts:
the tree over the 18 joints rooted at the neck); each hand has 21 joints (wrist, then four
per finger from knuckle to tip) and 20 parts. Hand keypoints are listed for a left hand;
the right hand uses the same order. Feet have big toe, small toe and heel. The face points
are a subset of MediaPipe's 468-point face mesh, on the eyes, brows, nose and mouth (the
paper likewise ignores the face contour); ``FACE_MESH_INDEX`` gives each one's index.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

BODY_KEYPOINTS: tuple[str, ...] = (
    "nose",
    "neck",
    "R_shoulder",
    "R_elbow",
    "R_wrist",
    "L_shoulder",
    "L_elbow",
    "L_wrist",
    "R_hip",
    "R_knee",
    "R_ankle",
    "L_hip",
    "L_knee",
    "L_ankle",
    "R_eye",
    "L_eye",
    "R_ear",
    "L_ear",
)

# (parent, child) indices into BODY_KEYPOINTS; the POF of a part points parent -> child.
BODY_PARTS: tuple[tuple[int, int], ...] = (
    (1, 2),
    (2, 3),
    (3, 4),  # right arm
    (1, 5),
    (5, 6),
    (6, 7),  # left arm
    (1, 8),
    (8, 9),
    (9, 10),  # right leg (neck -> hip is the torso side)
    (1, 11),
    (11, 12),
    (12, 13),  # left leg
    (1, 0),  # neck -> nose
    (0, 14),
    (14, 16),  # right eye, ear
    (0, 15),
    (15, 17),  # left eye, ear
)

_FINGERS = ("thumb", "index", "middle", "ring", "pinky")
HAND_KEYPOINTS: tuple[str, ...] = ("wrist",) + tuple(
    f"{finger}{k}" for finger in _FINGERS for k in range(1, 5)
)
HAND_PARTS: tuple[tuple[int, int], ...] = tuple(
    (0 if k == 0 else 1 + 4 * f + k - 1, 1 + 4 * f + k) for f in range(5) for k in range(4)
)

FOOT_KEYPOINTS: tuple[str, ...] = ("big_toe", "small_toe", "heel")

# Face keypoints: (name, index in MediaPipe's 468-point face mesh). "R" is the subject's right.
_FACE: tuple[tuple[str, int], ...] = (
    ("R_brow_outer", 70),
    ("R_brow_mid_outer", 63),
    ("R_brow_mid", 105),
    ("R_brow_mid_inner", 66),
    ("R_brow_inner", 107),
    ("L_brow_inner", 336),
    ("L_brow_mid_inner", 296),
    ("L_brow_mid", 334),
    ("L_brow_mid_outer", 293),
    ("L_brow_outer", 300),
    ("R_eye_outer", 33),
    ("R_eye_upper", 159),
    ("R_eye_inner", 133),
    ("R_eye_lower", 145),
    ("L_eye_inner", 362),
    ("L_eye_upper", 386),
    ("L_eye_outer", 263),
    ("L_eye_lower", 374),
    ("nose_bridge", 168),
    ("nose_tip", 1),
    ("nose_base", 2),
    ("R_nostril", 64),
    ("L_nostril", 294),
    ("mouth_R", 61),
    ("lip_upper_outer", 0),
    ("mouth_L", 291),
    ("lip_lower_outer", 17),
    ("lip_upper_inner", 13),
    ("lip_lower_inner", 14),
    ("chin", 152),
)
FACE_KEYPOINTS: tuple[str, ...] = tuple(name for name, _ in _FACE)
FACE_MESH_INDEX: np.ndarray = np.array([i for _, i in _FACE], dtype=np.int64)  # (K,)
# Each face keypoint in the 68-point iBUG 300-W face (OpenPose's face-70 and COCO-WholeBody
# share its first 68): the point(s) to average.
FACE_FROM_IBUG68: dict[str, tuple[int, ...]] = {
    "R_brow_outer": (17,),
    "R_brow_mid_outer": (18,),
    "R_brow_mid": (19,),
    "R_brow_mid_inner": (20,),
    "R_brow_inner": (21,),
    "L_brow_inner": (22,),
    "L_brow_mid_inner": (23,),
    "L_brow_mid": (24,),
    "L_brow_mid_outer": (25,),
    "L_brow_outer": (26,),
    "R_eye_outer": (36,),
    "R_eye_upper": (37, 38),
    "R_eye_inner": (39,),
    "R_eye_lower": (40, 41),
    "L_eye_inner": (42,),
    "L_eye_upper": (43, 44),
    "L_eye_outer": (45,),
    "L_eye_lower": (46, 47),
    "nose_bridge": (27,),
    "nose_tip": (30,),
    "nose_base": (33,),
    "R_nostril": (31,),
    "L_nostril": (35,),
    "mouth_R": (48,),
    "lip_upper_outer": (51,),
    "mouth_L": (54,),
    "lip_lower_outer": (57,),
    "lip_upper_inner": (62,),
    "lip_lower_inner": (66,),
    "chin": (8,),
}


def parts_array(parts: tuple[tuple[int, int], ...]) -> np.ndarray:
    """Return the parts as a ``(P, 2) int64`` array of (parent, child) keypoint indices."""
    return np.asarray(parts, dtype=np.int64).reshape(-1, 2)


def hand_keypoint_names(side: str) -> tuple[str, ...]:
    """Hand keypoint names prefixed with the side, e.g. ``L_index2``; side is "L" or "R"."""
    if side not in ("L", "R"):
        raise ValueError(f"side must be 'L' or 'R', not {side!r}")
    return tuple(f"{side}_{name}" for name in HAND_KEYPOINTS)


class Group(str, Enum):
    """The keypoint groups: one vocabulary for detect, the body model, fit, eval and export.

    A member is its name as a string (``Group.L_hand == "L_hand"``, a dict keyed by groups
    is read with plain names), so files keep the names they always had. ``Group.parse``
    checks a name where it comes in. Detect records prefix a group's fields with its name
    (``L_hand_xy``; the feet share ``feet_*``): :attr:`record_prefix` (docs/format.md).
    """

    body = "body"
    L_hand = "L_hand"
    R_hand = "R_hand"
    L_foot = "L_foot"
    R_foot = "R_foot"
    face = "face"

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    @classmethod
    def parse(cls, name: str) -> Group:
        """The group called ``name``; ValueError naming the choices when there is none."""
        try:
            return cls(name)
        except ValueError as err:
            choices = ", ".join(g.value for g in cls)
            raise ValueError(f"unknown keypoint group {name!r} (one of {choices})") from err

    @property
    def is_hand(self) -> bool:
        return self in (Group.L_hand, Group.R_hand)

    @property
    def is_foot(self) -> bool:
        return self in (Group.L_foot, Group.R_foot)

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """The group's K keypoint names, in record order (a hand's are a left hand's)."""
        if self is Group.body:
            return BODY_KEYPOINTS
        if self.is_hand:
            return HAND_KEYPOINTS
        if self.is_foot:
            return FOOT_KEYPOINTS
        return FACE_KEYPOINTS

    @property
    def parts(self) -> tuple[tuple[int, int], ...]:
        """The (parent, child) parts with a POF; empty for the feet and the face."""
        if self is Group.body:
            return BODY_PARTS
        return HAND_PARTS if self.is_hand else ()

    @property
    def record_prefix(self) -> str:
        """The prefix of this group's fields in detect records: its name (``L_hand_xy``,
        ...; since record schema 2, before which the hands were ``left_hand`` /
        ``right_hand``), but the two feet share ``feet_xy`` (2, 3, 2) and ``feet_conf``
        (2, 3), left foot first."""
        return "feet" if self.is_foot else self.value


# Every group, in the order the body model and fit stack them.
KEYPOINT_GROUPS: tuple[Group, ...] = tuple(Group)
# The groups with Part Orientation Fields.
POF_GROUPS: tuple[Group, ...] = tuple(g for g in Group if g.parts)
