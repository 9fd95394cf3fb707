"""The in-memory body model, its parameters, and the ``.npz`` format it is stored in.

A :class:`BodyModel` holds plain arrays (float64 in memory, float32 on disk); the math lives
in :mod:`monocap.body.lbs` and :mod:`monocap.body.keypoints`. Every field of the file is
listed in docs/body_model.md.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import zipfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from monocap.body import lbs
from monocap.errors import BadModelFile, SourceNotFound, UsageError

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
KEYPOINT_GROUPS: tuple[str, ...] = ("body", "L_hand", "R_hand", "L_foot", "R_foot", "face")


@dataclasses.dataclass(frozen=True)
class KeypointGroup:
    """Model keypoints, each a fixed linear combination of rest vertices and joint heads.

    Keypoint ``k`` is ``sum(vertex_weight[i] * vertex(vertex_index[i]) for vertex_kp[i] == k)``
    plus the same over joints (a joint is its posed head). All arrays are 1-D and aligned.
    """

    names: tuple[str, ...]
    vertex_kp: np.ndarray  # (Nv,) int64, keypoint of each term
    vertex_index: np.ndarray  # (Nv,) int64
    vertex_weight: np.ndarray  # (Nv,) float64
    joint_kp: np.ndarray  # (Nj,) int64
    joint_index: np.ndarray  # (Nj,) int64
    joint_weight: np.ndarray  # (Nj,) float64


@dataclasses.dataclass(frozen=True)
class PriorBlock:
    """A Gaussian pose prior ``||A (theta[joints].ravel() - mu)||^2`` over some joints."""

    joints: np.ndarray  # (n,) int64
    mu: np.ndarray  # (3n,) float64, radians
    A: np.ndarray  # (m, 3n) float64, 1/radians


@dataclasses.dataclass(frozen=True)
class BodyModel:
    """A skinned total-body model (see the module and docs/body_model.md for the axes).

    Coordinates: metres, model frame x = subject's left, y = down, z = back, so that a zero
    pose with ``t = (0, 0, d)`` stands upright facing an OpenCV camera at the origin.
    """

    name: str
    source: str
    joint_names: tuple[str, ...]
    parents: np.ndarray  # (J,) int64, -1 for the root
    template: np.ndarray  # (V, 3) metres
    faces: np.ndarray  # (T, 3) int64
    uv: np.ndarray  # (U, 2) texture coordinates in [0, 1]
    uv_faces: np.ndarray  # (T, 3) int64 into uv
    shape_basis: np.ndarray  # (V, 3, S) metres per unit phi
    joints_template: np.ndarray  # (J, 3) rest joint heads, metres
    joints_shape_basis: np.ndarray  # (J, 3, S)
    expr_names: tuple[str, ...]
    expr_vertices: np.ndarray  # (Vf,) int64, the vertices the expressions move
    expr_basis: np.ndarray  # (Vf, 3, E) metres per unit sigma
    skin_index: np.ndarray  # (V, k) int64
    skin_weight: np.ndarray  # (V, k) float64, rows sum to 1
    keypoints: dict[str, KeypointGroup]
    joint_groups: dict[str, tuple[int, ...]]  # named sets of joints the fitter may free
    coupling_dst: np.ndarray  # (C,) int64: theta_eff[dst] += M @ theta[src]
    coupling_src: np.ndarray  # (C,) int64
    coupling_matrix: np.ndarray  # (C, 3, 3)
    prior: dict[str, PriorBlock]
    limit_frames: np.ndarray  # (J, 3, 3) columns: anatomical axes (twist, flex, abduct)
    limit_lower: np.ndarray  # (J, 3) radians about those axes
    limit_upper: np.ndarray  # (J, 3)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_vertices(self) -> int:
        return len(self.template)

    @property
    def n_shape(self) -> int:
        return self.shape_basis.shape[2]

    @property
    def n_expr(self) -> int:
        return self.expr_basis.shape[2]

    def joint(self, name: str) -> int:
        """Index of a joint by name."""
        try:
            return self.joint_names.index(name)
        except ValueError as err:
            raise UsageError(f"model {self.name!r} has no joint {name!r}") from err

    @functools.cached_property
    def levels(self) -> list[np.ndarray]:
        return lbs.kinematic_levels(self.parents)

    @functools.cached_property
    def subtree(self) -> np.ndarray:
        return lbs.subtree_matrix(self.parents)

    @functools.cached_property
    def weights(self) -> sp.csr_matrix:
        return lbs.skinning_weights_matrix(self.skin_index, self.skin_weight, self.n_joints)


@dataclasses.dataclass(frozen=True)
class BodyParams:
    """Model parameters: theta (J, 3) axis-angle radians, t (3,) metres, phi (S,), sigma (E,)."""

    theta: np.ndarray
    t: np.ndarray
    phi: np.ndarray
    sigma: np.ndarray

    @staticmethod
    def zeros(model: BodyModel) -> BodyParams:
        return BodyParams(
            theta=np.zeros((model.n_joints, 3)),
            t=np.zeros(3),
            phi=np.zeros(model.n_shape),
            sigma=np.zeros(model.n_expr),
        )

    def replace(self, **changes: np.ndarray) -> BodyParams:
        return dataclasses.replace(self, **changes)


# ---------------------------------------------------------------------------------- math
def rest_vertices(model: BodyModel, phi: np.ndarray, sigma: np.ndarray | None = None) -> np.ndarray:
    """Rest-pose vertices ``(V, 3)`` metres for shape phi (S,) and expression sigma (E,)."""
    verts = lbs.blend_shapes(model.template, model.shape_basis, phi)
    if sigma is not None and model.n_expr and np.any(sigma):
        verts = verts.copy()
        verts[model.expr_vertices] += model.expr_basis @ np.asarray(sigma, dtype=np.float64)
    return verts


def rest_joints(model: BodyModel, phi: np.ndarray) -> np.ndarray:
    """Rest joint heads ``(J, 3)`` metres, linear in phi (S,)."""
    return lbs.blend_shapes(model.joints_template, model.joints_shape_basis, phi)


def effective_pose(model: BodyModel, theta: np.ndarray) -> np.ndarray:
    """Apply the joint coupling (twist bones, toes): ``(J, 3) -> (J, 3)``, linear in theta."""
    theta = np.asarray(theta, dtype=np.float64)
    if len(model.coupling_dst) == 0:
        return theta
    out = theta.copy()
    np.add.at(
        out,
        model.coupling_dst,
        np.einsum("cab,cb->ca", model.coupling_matrix, theta[model.coupling_src]),
    )
    return out


def coupling_matrix(model: BodyModel) -> np.ndarray:
    """The linear map of :func:`effective_pose` as a ``(3J, 3J)`` matrix."""
    n = model.n_joints
    mat = np.eye(3 * n)
    for d, s, m in zip(model.coupling_dst, model.coupling_src, model.coupling_matrix, strict=True):
        mat[3 * d : 3 * d + 3, 3 * s : 3 * s + 3] += m
    return mat


def pose_from_effective(model: BodyModel, theta_eff: np.ndarray) -> np.ndarray:
    """The theta (J, 3) whose :func:`effective_pose` is ``theta_eff`` (J, 3)."""
    flat = np.linalg.solve(coupling_matrix(model), np.asarray(theta_eff, float).reshape(-1))
    return flat.reshape(-1, 3)


def pose(model: BodyModel, params: BodyParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward kinematics: ``G`` (J, 3, 3), posed heads ``w`` (J, 3) and rest heads (J, 3)."""
    heads = rest_joints(model, params.phi)
    rot = lbs.rodrigues(effective_pose(model, params.theta))
    G, w = lbs.forward_kinematics(rot, np.asarray(params.t, float), heads, model.parents)
    return G, w, heads


def skin_mesh(model: BodyModel, params: BodyParams) -> np.ndarray:
    """All posed vertices ``(V, 3)`` metres in the model (camera) frame."""
    G, w, heads = pose(model, params)
    return lbs.skin(rest_vertices(model, params.phi, params.sigma), model.weights, G, w, heads)


def posed_joints(model: BodyModel, params: BodyParams) -> np.ndarray:
    """Posed joint heads ``(J, 3)`` metres."""
    return pose(model, params)[1]


# ---------------------------------------------------------------------------------- files
def _strings(values) -> np.ndarray:
    return np.asarray(list(values), dtype=np.str_)


def save_body_model(model: BodyModel, path: Path) -> None:
    """Write a model as a compressed ``.npz`` (float32 arrays, no pickles)."""
    f32 = np.float32
    arrays: dict[str, np.ndarray] = {
        "format_version": np.asarray(FORMAT_VERSION),
        "name": np.asarray(model.name),
        "source": np.asarray(model.source),
        "joint_names": _strings(model.joint_names),
        "parents": model.parents.astype(np.int16),
        "template": model.template.astype(f32),
        "faces": model.faces.astype(np.int32),
        "uv": model.uv.astype(f32),
        "uv_faces": model.uv_faces.astype(np.int32),
        "shape_basis": model.shape_basis.astype(f32),
        "joints_template": model.joints_template.astype(f32),
        "joints_shape_basis": model.joints_shape_basis.astype(f32),
        "expr_names": _strings(model.expr_names),
        "expr_vertices": model.expr_vertices.astype(np.int32),
        "expr_basis": model.expr_basis.astype(f32),
        "skin_index": model.skin_index.astype(np.int16),
        "skin_weight": model.skin_weight.astype(f32),
        "coupling_dst": model.coupling_dst.astype(np.int16),
        "coupling_src": model.coupling_src.astype(np.int16),
        "coupling_matrix": model.coupling_matrix.astype(f32),
        "limit_frames": model.limit_frames.astype(f32),
        "limit_lower": model.limit_lower.astype(f32),
        "limit_upper": model.limit_upper.astype(f32),
        "group_names": _strings(model.joint_groups),
    }
    for gname, joints in model.joint_groups.items():
        arrays[f"group__{gname}"] = np.asarray(joints, dtype=np.int16)
    for kname, kp in model.keypoints.items():
        arrays[f"kp__{kname}__names"] = _strings(kp.names)
        for field in ("vertex_kp", "vertex_index", "joint_kp", "joint_index"):
            arrays[f"kp__{kname}__{field}"] = getattr(kp, field).astype(np.int32)
        arrays[f"kp__{kname}__vertex_weight"] = kp.vertex_weight.astype(f32)
        arrays[f"kp__{kname}__joint_weight"] = kp.joint_weight.astype(f32)
    arrays["prior_names"] = _strings(model.prior)
    for pname, block in model.prior.items():
        arrays[f"prior__{pname}__joints"] = block.joints.astype(np.int16)
        arrays[f"prior__{pname}__mu"] = block.mu.astype(f32)
        arrays[f"prior__{pname}__A"] = block.A.astype(f32)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


def _f64(data, key: str) -> np.ndarray:
    return np.asarray(data[key], dtype=np.float64)


def _i64(data, key: str) -> np.ndarray:
    return np.asarray(data[key], dtype=np.int64)


def read_body_model(path: Path) -> BodyModel:
    """Read a model ``.npz`` written by :func:`save_body_model`."""
    path = Path(path)
    if not path.is_file():
        raise SourceNotFound(f"body model file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            version = int(data["format_version"])
            if version != FORMAT_VERSION:
                raise BadModelFile(
                    f"{path}: body model format {version}, expected {FORMAT_VERSION}"
                )
            model = _from_arrays(data)
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as err:
        raise BadModelFile(f"{path}: not a readable monocap body model ({err})") from err
    validate(model, str(path))
    return model


def _from_arrays(data) -> BodyModel:
    keypoints = {}
    for kname in KEYPOINT_GROUPS:
        if f"kp__{kname}__names" not in data:
            continue
        p = f"kp__{kname}__"
        keypoints[kname] = KeypointGroup(
            names=tuple(str(s) for s in data[p + "names"]),
            vertex_kp=_i64(data, p + "vertex_kp"),
            vertex_index=_i64(data, p + "vertex_index"),
            vertex_weight=_f64(data, p + "vertex_weight"),
            joint_kp=_i64(data, p + "joint_kp"),
            joint_index=_i64(data, p + "joint_index"),
            joint_weight=_f64(data, p + "joint_weight"),
        )
    groups = {str(g): tuple(int(j) for j in data[f"group__{g}"]) for g in data["group_names"]}
    prior = {
        str(n): PriorBlock(
            joints=_i64(data, f"prior__{n}__joints"),
            mu=_f64(data, f"prior__{n}__mu"),
            A=_f64(data, f"prior__{n}__A"),
        )
        for n in data["prior_names"]
    }
    return BodyModel(
        name=str(data["name"]),
        source=str(data["source"]),
        joint_names=tuple(str(s) for s in data["joint_names"]),
        parents=_i64(data, "parents"),
        template=_f64(data, "template"),
        faces=_i64(data, "faces"),
        uv=_f64(data, "uv"),
        uv_faces=_i64(data, "uv_faces"),
        shape_basis=_f64(data, "shape_basis"),
        joints_template=_f64(data, "joints_template"),
        joints_shape_basis=_f64(data, "joints_shape_basis"),
        expr_names=tuple(str(s) for s in data["expr_names"]),
        expr_vertices=_i64(data, "expr_vertices"),
        expr_basis=_f64(data, "expr_basis"),
        skin_index=_i64(data, "skin_index"),
        skin_weight=_f64(data, "skin_weight"),
        keypoints=keypoints,
        joint_groups=groups,
        coupling_dst=_i64(data, "coupling_dst"),
        coupling_src=_i64(data, "coupling_src"),
        coupling_matrix=_f64(data, "coupling_matrix"),
        prior=prior,
        limit_frames=_f64(data, "limit_frames"),
        limit_lower=_f64(data, "limit_lower"),
        limit_upper=_f64(data, "limit_upper"),
    )


def validate(model: BodyModel, where: str) -> None:
    """Check that the arrays of a model agree in shape; raise BadModelFile if not."""
    n_v, n_j = model.n_vertices, model.n_joints
    problems = []
    checks = [
        (model.parents.shape == (n_j,), "parents"),
        (model.template.shape == (n_v, 3), "template"),
        (model.shape_basis.shape[:2] == (n_v, 3), "shape_basis"),
        (model.joints_template.shape == (n_j, 3), "joints_template"),
        (model.joints_shape_basis.shape == (n_j, 3, model.n_shape), "joints_shape_basis"),
        (
            model.expr_basis.shape == (len(model.expr_vertices), 3, len(model.expr_names)),
            "expr_basis",
        ),
        (
            model.skin_index.shape == model.skin_weight.shape and len(model.skin_index) == n_v,
            "skin weights",
        ),
        (model.faces.ndim == 2 and model.faces.shape[1] == 3, "faces"),
        (model.uv_faces.shape == model.faces.shape, "uv_faces"),
    ]
    problems += [name for ok, name in checks if not ok]
    if model.faces.size and (model.faces.min() < 0 or model.faces.max() >= n_v):
        problems.append("faces index out of range")
    if np.any(model.parents[1:] >= np.arange(1, n_j)) or model.parents[0] != -1:
        problems.append("parents not ordered root first")
    if model.skin_index.size and (model.skin_index.min() < 0 or model.skin_index.max() >= n_j):
        problems.append("skin_index out of range")
    for kname, kp in model.keypoints.items():
        if (kp.vertex_index.size and kp.vertex_index.max() >= n_v) or (
            kp.joint_index.size and kp.joint_index.max() >= n_j
        ):
            problems.append(f"keypoints {kname} index out of range")
    for gname, joints in model.joint_groups.items():
        if any(j < 0 or j >= n_j for j in joints):
            problems.append(f"joint group {gname} out of range")
    if problems:
        raise BadModelFile(f"{where}: inconsistent body model: {', '.join(problems)}")


def default_model_path() -> Path:
    """The body model shipped inside the package."""
    return Path(__file__).resolve().parent.parent / "data" / "body_default.npz"


def load_body_model(name: str = "default", model_dir: Path | None = None) -> BodyModel:
    """Load a body model: ``"default"`` (shipped, from Anny), ``"adam"`` (needs model_dir,
    the Monocular Total Capture release files), or a path to a model ``.npz``."""
    if name == "default":
        return read_body_model(default_model_path())
    if name == "adam":
        if model_dir is None:
            raise UsageError("--model adam needs --model-dir DIR with the Adam files")
        from monocap.body.adam import load_adam

        return load_adam(Path(model_dir))
    if name.endswith(".npz"):
        return read_body_model(Path(name))
    raise UsageError(f"unknown body model {name!r}: use 'default', 'adam' or a path to an .npz")
