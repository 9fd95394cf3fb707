"""A small human-shaped body model for the fitting tests (no files needed).

A 56-joint rig in the body model's axes (metres; x = subject's left, y = down, z = back):
pelvis, spine, neck, head, arms, legs, and 20 finger joints per hand. Its keypoint groups
follow skeleton.py: the body's COCO-18 (joint heads, plus nose/eyes/ears as head vertices),
21 per hand (wrist and finger joint heads), 3 per foot and 30 face points (head vertices,
moved by 4 expression channels). Four shape components scale lengths.
"""

from __future__ import annotations

import numpy as np

from monocap import skeleton
from monocap.body.model import BodyModel, BodyParams, KeypointGroup, PriorBlock
from monocap.fit.model import KeypointModel

_FINGER_DIRS = np.array(
    [[0.7, 0.3, -0.6], [0.2, 1.0, -0.1], [0.0, 1.0, 0.0], [-0.2, 1.0, 0.05], [-0.4, 0.9, 0.1]]
)


def _joints() -> tuple[list[str], list[int], list[np.ndarray]]:
    names, parents, heads = [], [], []

    def add(name, parent, head):
        names.append(name)
        parents.append(names.index(parent) if parent else -1)
        heads.append(np.asarray(head, dtype=float))

    add("pelvis", None, (0, 0, 0))
    add("spine", "pelvis", (0, -0.25, 0))
    add("neck", "spine", (0, -0.5, 0))
    add("head", "neck", (0, -0.6, 0))
    for side, sx in (("R", -1.0), ("L", 1.0)):
        add(f"{side}_shoulder", "neck", (0.18 * sx, -0.48, 0))
        add(f"{side}_elbow", f"{side}_shoulder", (0.26 * sx, -0.2, 0.02))
        add(f"{side}_wrist", f"{side}_elbow", (0.3 * sx, 0.05, -0.02))
    for side, sx in (("R", -1.0), ("L", 1.0)):
        add(f"{side}_hip", "pelvis", (0.1 * sx, 0.02, 0))
        add(f"{side}_knee", f"{side}_hip", (0.11 * sx, 0.44, 0.01))
        add(f"{side}_ankle", f"{side}_knee", (0.11 * sx, 0.86, 0.04))
    for side, sx in (("L", 1.0), ("R", -1.0)):
        wrist = np.asarray(heads[names.index(f"{side}_wrist")])
        for f, d in enumerate(_FINGER_DIRS):
            d = np.array([d[0] * sx, d[1], d[2]]) / np.linalg.norm(d)
            base = wrist + np.array([0.015 * (2 - f) * sx, 0.03, 0.0])
            parent = f"{side}_wrist"
            for k, length in enumerate((0.04, 0.03, 0.022, 0.018)):
                base = base + d * (length if k else 0.05)
                add(f"{side}_f{f}{k}", parent, base)
                parent = f"{side}_f{f}{k}"
    return names, parents, heads


def make_human(n_shape: int = 4, n_expr: int = 4, seed: int = 0) -> BodyModel:
    names, parents, heads = _joints()
    heads = np.stack(heads)
    n_j = len(names)
    j = names.index
    rng = np.random.default_rng(seed)
    head = heads[j("head")]
    # Head vertices: nose, eyes, ears (body group), then the 30 face points.
    fixed = np.array(
        [
            [0, -0.02, -0.11],
            [-0.035, -0.05, -0.09],
            [0.035, -0.05, -0.09],
            [-0.08, -0.03, 0.0],
            [0.08, -0.03, 0.0],
        ]
    )
    n_face = len(skeleton.FACE_KEYPOINTS)
    ang = np.linspace(-1.0, 1.0, n_face)
    face = np.stack([0.06 * ang, -0.06 + 0.1 * rng.random(n_face), -0.1 + 0.02 * ang**2], 1)
    feet = []
    for side in ("L", "R"):
        a = heads[j(f"{side}_ankle")]
        sx = 1.0 if side == "L" else -1.0
        feet += [a + (0.02 * sx, 0.07, -0.15), a + (0.06 * sx, 0.07, -0.12), a + (0, 0.08, 0.05)]
    template = np.concatenate([head + fixed, head + face, np.stack(feet)])
    n_v = len(template)
    bone = np.array([j("head")] * (5 + n_face) + [j("L_ankle")] * 3 + [j("R_ankle")] * 3)
    # Shape: overall scale, limb length, shoulder width, head size (metres per unit phi).
    basis_j = np.zeros((n_j, 3, n_shape))
    basis_v = np.zeros((n_v, 3, n_shape))
    basis_j[:, :, 0] = 0.05 * heads
    basis_v[:, :, 0] = 0.05 * template
    limbs = [
        i
        for i, n in enumerate(names)
        if "elbow" in n or "wrist" in n or "knee" in n or "ankle" in n
    ]
    if n_shape > 1:
        for i in limbs:
            basis_j[i, :, 1] = 0.04 * (heads[i] - heads[parents[i]])
    if n_shape > 2:
        for i, n in enumerate(names):
            if "shoulder" in n:
                basis_j[i, 0, 2] = 0.02 * np.sign(heads[i, 0])
    if n_shape > 3:
        basis_v[: 5 + n_face, :, 3] = 0.1 * (template[: 5 + n_face] - head)
    expr_vertices = np.arange(5, 5 + n_face)
    expr_basis = rng.normal(size=(n_face, 3, n_expr)) * 0.004
    body_names = skeleton.BODY_KEYPOINTS
    joint_of = {
        "neck": "neck",
        "R_shoulder": "R_shoulder",
        "R_elbow": "R_elbow",
        "R_wrist": "R_wrist",
        "L_shoulder": "L_shoulder",
        "L_elbow": "L_elbow",
        "L_wrist": "L_wrist",
        "R_hip": "R_hip",
        "R_knee": "R_knee",
        "R_ankle": "R_ankle",
        "L_hip": "L_hip",
        "L_knee": "L_knee",
        "L_ankle": "L_ankle",
    }
    vert_of = {"nose": 0, "R_eye": 1, "L_eye": 2, "R_ear": 3, "L_ear": 4}
    jk = [k for k, n in enumerate(body_names) if n in joint_of]
    vk = [k for k, n in enumerate(body_names) if n in vert_of]

    def group(names_, vkp, vidx, jkp, jidx) -> KeypointGroup:
        return KeypointGroup(
            tuple(names_),
            np.asarray(vkp, np.int64),
            np.asarray(vidx, np.int64),
            np.ones(len(vkp)),
            np.asarray(jkp, np.int64),
            np.asarray(jidx, np.int64),
            np.ones(len(jkp)),
        )

    groups = {
        "body": group(
            body_names,
            vk,
            [vert_of[body_names[k]] for k in vk],
            jk,
            [j(joint_of[body_names[k]]) for k in jk],
        ),
        "face": group(skeleton.FACE_KEYPOINTS, range(n_face), expr_vertices, [], []),
        "L_foot": group(skeleton.FOOT_KEYPOINTS, range(3), range(5 + n_face, 8 + n_face), [], []),
        "R_foot": group(skeleton.FOOT_KEYPOINTS, range(3), range(8 + n_face, 11 + n_face), [], []),
    }
    for side in ("L", "R"):
        hj = [j(f"{side}_wrist")] + [j(f"{side}_f{f}{k}") for f in range(5) for k in range(4)]
        groups[f"{side}_hand"] = group(skeleton.HAND_KEYPOINTS, [], [], range(21), hj)
    joint_groups = {
        "root": (j("pelvis"),),
        "torso": (j("spine"), j("neck")),
        "head": (j("head"),),
        "arms": tuple(j(f"{s}_{p}") for s in "RL" for p in ("shoulder", "elbow", "wrist")),
        "legs": tuple(j(f"{s}_{p}") for s in "RL" for p in ("hip", "knee")),
        "feet": (j("R_ankle"), j("L_ankle")),
    }
    for side in ("L", "R"):
        joint_groups[f"{side}_hand"] = tuple(
            j(f"{side}_f{f}{k}") for f in range(5) for k in range(4)
        )
    body_joints = np.array(
        sorted(set(range(n_j)) - set(joint_groups["L_hand"]) - set(joint_groups["R_hand"]) - {0})
    )
    prior = {
        "body": PriorBlock(
            body_joints, np.zeros(3 * len(body_joints)), np.eye(3 * len(body_joints)) / 1.0
        )
    }
    for side in ("L", "R"):
        hj = np.array(joint_groups[f"{side}_hand"])
        prior[f"{side}_hand"] = PriorBlock(hj, np.zeros(3 * len(hj)), np.eye(3 * len(hj)) / 1.0)
    return BodyModel(
        name="test-human",
        source="tests",
        joint_names=tuple(names),
        parents=np.array(parents),
        template=template,
        faces=np.zeros((0, 3), np.int64),
        uv=np.zeros((0, 2)),
        uv_faces=np.zeros((0, 3), np.int64),
        shape_basis=basis_v,
        joints_template=heads,
        joints_shape_basis=basis_j,
        expr_names=tuple(f"expr{i}" for i in range(n_expr)),
        expr_vertices=expr_vertices,
        expr_basis=expr_basis,
        skin_index=bone[:, None],
        skin_weight=np.ones((n_v, 1)),
        keypoints=groups,
        joint_groups=joint_groups,
        coupling_dst=np.zeros(0, np.int64),
        coupling_src=np.zeros(0, np.int64),
        coupling_matrix=np.zeros((0, 3, 3)),
        prior=prior,
        limit_frames=np.broadcast_to(np.eye(3), (n_j, 3, 3)).copy(),
        limit_lower=np.full((n_j, 3), -np.pi),
        limit_upper=np.full((n_j, 3), np.pi),
    )


INTR = (1000.0, 1000.0, 640.0, 360.0)
SIZE = (1280, 720)


def random_pose(
    model: BodyModel,
    seed: int,
    scale: float = 0.25,
    depth: float = 3.5,
    phi: np.ndarray | None = None,
) -> BodyParams:
    """A pose with every joint turned by about ``scale`` rad, standing ``depth`` m away."""
    rng = np.random.default_rng(seed)
    p = BodyParams.zeros(model)
    theta = rng.normal(size=p.theta.shape) * scale
    theta[0] = rng.normal(size=3) * 0.3
    sigma = rng.normal(size=model.n_expr) * 0.5
    phi = np.zeros(model.n_shape) if phi is None else np.asarray(phi, float)
    return p.replace(theta=theta, t=np.array([0.1, 0.15, depth]), phi=phi, sigma=sigma)


def root_relative_errors(
    model: BodyModel, km: KeypointModel, truth: BodyParams, fitted: BodyParams
) -> np.ndarray:
    """Per-joint 3D errors (J,) metres after aligning the root joints (MPJPE convention)."""
    a, b = km.joints(truth), km.joints(fitted)
    return np.linalg.norm((a - a[0]) - (b - b[0]), axis=1)


def body_joints(model: BodyModel) -> np.ndarray:
    """Joints outside the hands."""
    hands = set(model.joint_groups["L_hand"]) | set(model.joint_groups["R_hand"])
    return np.array([j for j in range(model.n_joints) if j not in hands])


def detect_record(meas) -> dict[str, np.ndarray]:
    """The detect-record fields (docs/detect.md) of synthetic measurements, float32."""
    rec: dict[str, np.ndarray] = {}
    for group in ("body", "L_hand", "R_hand", "face"):
        prefix = group  # docs/format.md: a group's fields are prefixed with its name
        kp = meas.keypoints[group]
        rec[f"{prefix}_xy"] = kp.uv.astype(np.float32)
        rec[f"{prefix}_conf"] = kp.conf.astype(np.float32)
        if group in meas.pofs:
            rec[f"{prefix}_dir"] = meas.pofs[group].dirs.astype(np.float32)
            rec[f"{prefix}_dir_conf"] = meas.pofs[group].conf.astype(np.float32)
    rec["feet_xy"] = np.stack([meas.keypoints["L_foot"].uv, meas.keypoints["R_foot"].uv]).astype(
        np.float32
    )
    rec["feet_conf"] = np.stack(
        [meas.keypoints["L_foot"].conf, meas.keypoints["R_foot"].conf]
    ).astype(np.float32)
    return rec
