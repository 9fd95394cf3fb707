"""The in-memory body model and its parameters: plain dataclasses and their consistency check.

A :class:`BodyModel` holds plain arrays (float64 in memory); the forward math lives in
:mod:`monocap.body.forward`, :mod:`monocap.body.lbs` and :mod:`monocap.body.keypoints`, the
``.npz`` file format in :mod:`monocap.body.modelfile`, the name -> model dispatch in
:mod:`monocap.body.load`. Every field is listed in docs/body_model.md.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import scipy.sparse as sp

from monocap.body import lbs
from monocap.errors import BadModelFile, UsageError
from monocap.skeleton import KEYPOINT_GROUPS, POF_GROUPS, Group

__all__ = ["KEYPOINT_GROUPS", "BodyModel", "BodyParams", "KeypointGroup", "PriorBlock", "validate"]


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
    keypoints: dict[Group, KeypointGroup]  # keys: skeleton.Group (plain names read them)
    joint_groups: dict[str, tuple[int, ...]]  # named sets of joints the fitter may free
    coupling_dst: np.ndarray  # (C,) int64: theta_eff[dst] += M @ theta[src]
    coupling_src: np.ndarray  # (C,) int64
    coupling_matrix: np.ndarray  # (C, 3, 3)
    prior: dict[Group, PriorBlock]  # per POF group (body, L_hand, R_hand) the model has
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
    def coupling_dst_unique(self) -> bool:
        """Whether each coupled joint takes one source (then adding the couplings entry by
        entry needs no ufunc.at)."""
        return len(np.unique(self.coupling_dst)) == len(self.coupling_dst)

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
    unknown = [str(k) for k in model.keypoints if k not in KEYPOINT_GROUPS]
    unknown += [f"prior {k}" for k in model.prior if k not in POF_GROUPS]
    if unknown:
        problems.append(f"unknown group names {unknown}")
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
