"""Read the Adam model of the Monocular Total Capture release into a :class:`BodyModel`.

Adam (Joo, Simon, Sheikh, CVPR 2018) cannot be redistributed; a user who has the release
passes its directory (``--model adam --model-dir DIR``). The files and how the original
reader (FitAdam/src/totalmodel.cpp, ``LoadTotalDataFromJson`` / ``LoadTotalModelFromObj``)
interprets them:

- ``adam_v1_plus2.json``: sparse matrices as triplet lists whose first row is
  ``[rows, cols, 0]``: ``adam_J_regressor_big`` (3J x 3V, on interleaved xyz),
  ``small_coco_reg`` (19 x V, rows in the cocoplus order below); ``kintree_table``
  (2 x J: parent ids, joint ids); ``correspond_adam2{lHand,rHand}_{adamIdx,*HandIdx}``
  (Adam joints for OpenPose hand keypoints), ``correspond_adam2face70_{adamIdx,face70Idx}``
  (Adam vertices for OpenPose face-70 points); ``pose_prior_A``, ``pose_prior_mu``.
- ``adam_blendshapes_348_delta_norm.json``: the body shape space, ``mu`` (3V) and ``Uw1``
  (3V x >= 30). (Despite its name the reader takes the shape PCA from it.)
- ``InitializeAdamData.h``: C arrays ``blendW_data`` (V x J skinning weights, row-major) and
  ``U_exp_data`` (3F x 200 face expression basis on the F face-model points).
- ``mesh_nofeet.obj``: the mesh (v, vt, triangles ``f v/vt/vn``).
- ``correspondences_nofeet.txt``: per total vertex ``vertex source v0 v1 v2 w0 w1 w2``;
  source 1 (face) maps the expression basis onto the mesh (scaled by 100, as the reader).

Adam works in centimetres, y up, face towards +z (SMPL's frame); we convert to metres and
to our frame (x left, y down, z back: a half turn about x), so zero pose faces the camera.
Theta is standard axis-angle (SMPL's sign; MTC's fitter stores the inverse). The feet keypoints
use the vertex ids of the real 18,540-vertex mesh (from the reader's fitting code) and are
omitted for other meshes.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from monocap import skeleton
from monocap.body.model import BodyModel, KeypointGroup, PriorBlock, validate
from monocap.errors import BadModelFile, SourceNotFound

log = logging.getLogger(__name__)

FILES = (
    "adam_v1_plus2.json",
    "adam_blendshapes_348_delta_norm.json",
    "InitializeAdamData.h",
    "mesh_nofeet.obj",
    "correspondences_nofeet.txt",
)
CM = 0.01  # Adam's centimetres to metres
# Adam's frame is SMPL's (y up, the face towards +z, as mesh_nofeet.obj shows); ours is
# x left, y down, z back: a half turn about x. (x = the subject's left in both.)
AXES = np.diag([1.0, -1.0, -1.0])
SMPL_JOINTS = (
    "pelvis",
    "L_hip",
    "R_hip",
    "spine1",
    "L_knee",
    "R_knee",
    "spine2",
    "L_ankle",
    "R_ankle",
    "spine3",
    "L_foot",
    "R_foot",
    "neck",
    "L_collar",
    "R_collar",
    "head",
    "L_shoulder",
    "R_shoulder",
    "L_elbow",
    "R_elbow",
    "L_wrist",
    "R_wrist",
)
# small_coco_reg rows (cocoplus order: r/l ankle knee hip, wrists elbows shoulders, neck,
# head top, nose, l/r eye, l/r ear), as the reader's map_cocoreg_to_measure implies.
COCOREG_FOR_BODY = {
    "nose": 14,
    "neck": 12,
    "R_shoulder": 8,
    "R_elbow": 7,
    "R_wrist": 6,
    "L_shoulder": 9,
    "L_elbow": 10,
    "L_wrist": 11,
    "R_hip": 2,
    "R_knee": 1,
    "R_ankle": 0,
    "L_hip": 3,
    "L_knee": 4,
    "L_ankle": 5,
    "R_eye": 16,
    "L_eye": 15,
    "R_ear": 18,
    "L_ear": 17,
}
# Feet vertices of the real Adam mesh (the reader's fitting code): big toe, small toe, heel
# pair (their mean).
FEET_VERTICES = {"L": (12239, 12289, (12368, 12357)), "R": (14328, 14288, (14357, 14361))}
ADAM_VERTICES = 18540


def _triplets(value, name: str) -> sp.csr_matrix:
    """A sparse matrix from the reader's triplet list (first row ``[rows, cols, 0]``)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
        shape = (int(arr[0, 0]), int(arr[0, 1]))
        body = arr[1:]
        return sp.csr_matrix(
            (body[:, 2], (body[:, 0].astype(np.int64), body[:, 1].astype(np.int64))), shape=shape
        )
    except (ValueError, IndexError, TypeError) as err:
        raise BadModelFile(f"Adam: {name} is not a triplet list ({err})") from err


def read_c_arrays(path: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The named ``double name[] = { ... };`` arrays of a C header, as flat float64."""
    text = path.read_text(errors="replace")
    out = {}
    for name in names:
        m = re.search(rf"\b{name}\s*\[[^\]]*\]\s*=\s*\{{", text)
        if m is None:
            raise BadModelFile(f"{path}: no array {name}")
        end = text.index("}", m.end())
        body = re.sub(r"[^0-9eE+\-.,]", "", text[m.end() : end])
        out[name] = np.array([float(v) for v in body.split(",") if v], dtype=np.float64)
    return out


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (V, 3), uv (U, 2), faces (T, 3) and uv faces (T, 3) of a triangle OBJ."""
    verts, uvs, faces, uv_faces = [], [], [], []
    for line in path.read_text(errors="replace").splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append([float(x) for x in parts[1:4]])
        elif parts[0] == "vt":
            uvs.append([float(x) for x in parts[1:3]])
        elif parts[0] == "f":
            corners = [p.split("/") for p in parts[1:4]]
            faces.append([int(c[0]) - 1 for c in corners])
            uv_faces.append(
                [int(c[1]) - 1 if len(c) > 1 and c[1] else int(c[0]) - 1 for c in corners]
            )
    return (
        np.array(verts, dtype=np.float64).reshape(-1, 3),
        np.array(uvs).reshape(-1, 2),
        np.array(faces, dtype=np.int64).reshape(-1, 3),
        np.array(uv_faces, dtype=np.int64).reshape(-1, 3),
    )


def _expressions(corr_path: Path, u_exp: np.ndarray, n_v: int):
    """Face expression basis on the mesh: (vertex ids, (Vf, 3, E)) metres."""
    rows = np.loadtxt(corr_path, ndmin=2)
    if rows.shape[1] != 8:
        raise BadModelFile(f"{corr_path}: expected 8 columns per line, found {rows.shape[1]}")
    face = rows[rows[:, 1] == 1]
    n_pts = u_exp.shape[0] // 3
    basis = u_exp.reshape(n_pts, 3, -1)
    targets = face[:, 0].astype(np.int64)
    src = face[:, 2:5].astype(np.int64)
    w = np.where(face[:, 5:8] >= 0.001, face[:, 5:8], 0.0)  # the reader drops tiny weights
    if targets.size and (targets.max() >= n_v or src.max() >= n_pts):
        raise BadModelFile(f"{corr_path}: indices out of range of the mesh or face model")
    expr = np.einsum("vk,vkae->vae", w, basis[src]) * 100.0 * CM  # reader's x100, then cm->m
    expr = np.einsum("ab,vbe->vae", AXES, expr)
    uniq, inv = np.unique(targets, return_inverse=True)
    summed = np.zeros((len(uniq),) + expr.shape[1:])
    np.add.at(summed, inv, expr)  # a vertex listed twice gets both contributions
    return uniq, summed


def _keypoints(data: dict, coco: sp.csr_matrix, n_v: int) -> dict[str, KeypointGroup]:
    groups: dict[str, KeypointGroup] = {}
    empty_i, empty_f = np.zeros(0, np.int64), np.zeros(0)
    coco = coco.tocsr()
    vk, vi, vw = [], [], []
    for k, name in enumerate(skeleton.BODY_KEYPOINTS):
        row = coco.getrow(COCOREG_FOR_BODY[name])
        vk += [k] * row.nnz
        vi += list(row.indices)
        vw += list(row.data)
    groups["body"] = KeypointGroup(
        skeleton.BODY_KEYPOINTS,
        np.array(vk, np.int64),
        np.array(vi, np.int64),
        np.array(vw, np.float64),
        empty_i,
        empty_i,
        empty_f,
    )
    for side, key, wrist in (("L", "lHand", 20), ("R", "rHand", 21)):
        adam = np.asarray(data[f"correspond_adam2{key}_adamIdx"], dtype=np.int64).reshape(-1)
        hand = np.asarray(data[f"correspond_adam2{key}_{key}Idx"], dtype=np.int64).reshape(-1)
        joint_of = dict(zip(hand.tolist(), adam.tolist(), strict=True))
        joint_of.setdefault(0, wrist)  # the wrist is a body joint (the paper's J^LH_0 = J^B_7)
        kp = [k for k in range(len(skeleton.HAND_KEYPOINTS)) if k in joint_of]
        if len(kp) != len(skeleton.HAND_KEYPOINTS):
            raise BadModelFile(f"Adam: {key} correspondences cover {len(kp)} of 21 keypoints")
        groups[f"{side}_hand"] = KeypointGroup(
            skeleton.hand_keypoint_names(side),
            empty_i,
            empty_i,
            empty_f,
            np.arange(21),
            np.array([joint_of[k] for k in kp]),
            np.ones(21),
        )
    if n_v == ADAM_VERTICES:
        for side, (big, small, heel) in FEET_VERTICES.items():
            groups[f"{side}_foot"] = KeypointGroup(
                skeleton.FOOT_KEYPOINTS,
                np.array([0, 1, 2, 2]),
                np.array([big, small, *heel]),
                np.array([1.0, 1.0, 0.5, 0.5]),
                empty_i,
                empty_i,
                empty_f,
            )
    f_idx = np.asarray(data["correspond_adam2face70_face70Idx"], dtype=np.int64).reshape(-1)
    f_vert = np.asarray(data["correspond_adam2face70_adamIdx"], dtype=np.int64).reshape(-1)
    vertex_of = dict(zip(f_idx.tolist(), f_vert.tolist(), strict=True))
    names, vk, vi, vw = [], [], [], []
    for name in skeleton.FACE_KEYPOINTS:
        have = [vertex_of[i] for i in skeleton.FACE_FROM_IBUG68[name] if i in vertex_of]
        if not have:
            continue  # e.g. the chin: Adam's correspondences skip the face contour
        k = len(names)
        names.append(name)
        vk += [k] * len(have)
        vi += have
        vw += [1.0 / len(have)] * len(have)
    groups["face"] = KeypointGroup(
        tuple(names),
        np.array(vk, np.int64),
        np.array(vi, np.int64),
        np.array(vw),
        empty_i,
        empty_i,
        empty_f,
    )
    return groups


def _joint_names(n_j: int, data: dict) -> tuple[str, ...]:
    names = list(SMPL_JOINTS[: min(n_j, 22)]) + [f"joint{j}" for j in range(22, n_j)]
    for side, key in (("L", "lHand"), ("R", "rHand")):
        adam = np.asarray(data[f"correspond_adam2{key}_adamIdx"], dtype=np.int64).reshape(-1)
        hand = np.asarray(data[f"correspond_adam2{key}_{key}Idx"], dtype=np.int64).reshape(-1)
        for a, h in zip(adam.tolist(), hand.tolist(), strict=True):
            if a >= 22 and 0 <= h < 21:
                names[a] = f"{side}_{skeleton.HAND_KEYPOINTS[h]}"
    return tuple(names)


def load_adam(model_dir: Path) -> BodyModel:
    """Load the Adam release files from ``model_dir`` (see the module docstring)."""
    model_dir = Path(model_dir)
    missing = [f for f in FILES if not (model_dir / f).is_file()]
    if missing:
        raise SourceNotFound(f"Adam model directory {model_dir} lacks: {', '.join(missing)}")
    try:
        data = json.loads((model_dir / FILES[0]).read_text())
        pca = json.loads((model_dir / FILES[1]).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise BadModelFile(f"Adam: unreadable JSON in {model_dir} ({err})") from err
    try:
        return _assemble(model_dir, data, pca)
    except KeyError as err:
        raise BadModelFile(f"Adam: missing entry {err} in the files of {model_dir}") from err
    except ValueError as err:
        raise BadModelFile(f"Adam: inconsistent files in {model_dir} ({err})") from err


def _assemble(model_dir: Path, data: dict, pca: dict) -> BodyModel:
    verts, uv, faces, uv_faces = read_obj(model_dir / FILES[3])
    n_v = len(verts)
    mu = np.asarray(pca["mu"], dtype=np.float64).reshape(-1)
    U = np.asarray(pca["Uw1"], dtype=np.float64)
    if mu.size != 3 * n_v or U.shape[0] != 3 * n_v:
        raise BadModelFile(f"Adam: shape space has {mu.size // 3} vertices, mesh has {n_v}")
    n_s = min(30, U.shape[1])
    U = U[:, :n_s]
    kin = np.asarray(data["kintree_table"], dtype=np.int64)
    n_j = kin.shape[1]
    col_of = {int(i): c for c, i in enumerate(kin[1])}
    parents = np.array([-1] + [col_of[int(p)] for p in kin[0, 1:]], dtype=np.int64)
    jreg = _triplets(data["adam_J_regressor_big"], "adam_J_regressor_big")
    if jreg.shape != (3 * n_j, 3 * n_v):
        raise BadModelFile(f"Adam: joint regressor is {jreg.shape}, expected {(3 * n_j, 3 * n_v)}")
    arrays = read_c_arrays(model_dir / FILES[2], ("blendW_data", "U_exp_data"))
    blend = arrays["blendW_data"]
    if blend.size != n_v * n_j:
        raise BadModelFile(f"Adam: blendW_data has {blend.size} values, expected {n_v * n_j}")
    blend = blend.reshape(n_v, n_j)
    k = max(int((blend > 0).sum(axis=1).max()), 1)
    skin_index = np.argsort(-blend, axis=1)[:, :k]
    skin_weight = np.take_along_axis(blend, skin_index, axis=1)
    skin_weight /= np.maximum(skin_weight.sum(axis=1, keepdims=True), 1e-12)
    n_e = 200
    u_exp = arrays["U_exp_data"]
    if u_exp.size % (3 * n_e):
        raise BadModelFile(f"Adam: U_exp_data has {u_exp.size} values, not a multiple of 600")
    expr_vertices, expr_basis = _expressions(model_dir / FILES[4], u_exp.reshape(-1, n_e), n_v)
    coco = _triplets(data["small_coco_reg"], "small_coco_reg")
    keypoints = _keypoints(data, coco, n_v)
    groups = {
        "root": (0,),
        "torso": (3, 6, 9),
        "head": (12, 15),
        "legs": (1, 2, 4, 5),
        "feet": (7, 8, 10, 11),
        "arms": (13, 14, 16, 17, 18, 19, 20, 21),
        "L_hand": tuple(range(22, 42)),
        "R_hand": tuple(range(42, 62)),
    }
    groups["body"] = tuple(range(22))
    prior = {}
    if "pose_prior_mu" in data and "pose_prior_A" in data:
        # The release's SMPL prior covers 24 SMPL joints (72); Adam's fitter uses the
        # columns of its first 22 joints (FitToBody.cpp: A.block<72, 66>, mu.block<66, 1>).
        # It negates mu because its own angle-axis is inverted; ours is the standard (SMPL)
        # one, so mu is taken as stored.
        p_mu = np.asarray(data["pose_prior_mu"], dtype=np.float64).reshape(-1)
        p_A = np.asarray(data["pose_prior_A"], dtype=np.float64)
        n = min(66, p_mu.size, p_A.shape[1] if p_A.ndim == 2 else 0) // 3
        if n:
            # Re-express in our frame: theta_ours = AXES theta_adam per joint.
            rot = np.kron(np.eye(n), AXES)
            prior["body"] = PriorBlock(np.arange(n), rot @ p_mu[: 3 * n], p_A[:, : 3 * n] @ rot.T)
    model = BodyModel(
        name="adam",
        source=f"Adam (Joo, Simon, Sheikh 2018), Monocular Total Capture release "
        f"files in {model_dir}; not redistributable",
        joint_names=_joint_names(n_j, data),
        parents=parents,
        template=mu.reshape(n_v, 3) @ AXES.T * CM,
        faces=faces,
        uv=uv,
        uv_faces=uv_faces,
        shape_basis=np.einsum("ab,vbs->vas", AXES, U.reshape(n_v, 3, n_s)) * CM,
        joints_template=(jreg @ mu).reshape(n_j, 3) @ AXES.T * CM,
        joints_shape_basis=np.einsum("ab,jbs->jas", AXES, np.asarray(jreg @ U).reshape(n_j, 3, n_s))
        * CM,
        expr_names=tuple(f"adam_exp{e:03d}" for e in range(n_e)),
        expr_vertices=expr_vertices,
        expr_basis=expr_basis,
        skin_index=skin_index,
        skin_weight=skin_weight,
        keypoints=keypoints,
        joint_groups=groups,
        coupling_dst=np.zeros(0, np.int64),
        coupling_src=np.zeros(0, np.int64),
        coupling_matrix=np.zeros((0, 3, 3)),
        prior=prior,
        limit_frames=np.broadcast_to(np.eye(3), (n_j, 3, 3)).copy(),
        limit_lower=np.full((n_j, 3), -np.inf),
        limit_upper=np.full((n_j, 3), np.inf),
    )
    validate(model, str(model_dir))
    log.info("loaded Adam from %s: %d vertices, %d joints", model_dir, n_v, n_j)
    return model
