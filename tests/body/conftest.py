"""A small random body model for the math tests (no files needed)."""

from __future__ import annotations

import numpy as np
import pytest

from monocap.body.model import BodyModel, KeypointGroup, PriorBlock


def make_model(seed: int = 0, n_v: int = 80, n_s: int = 4, n_e: int = 3) -> BodyModel:
    rng = np.random.default_rng(seed)
    # root -> 1 -> 2 -> 3 (limb with twist 3 coupled to 2), root -> 4 -> 5, 5 -> 6, 5 -> 7
    parents = np.array([-1, 0, 1, 2, 0, 4, 5, 5])
    n_j = len(parents)
    heads = rng.normal(size=(n_j, 3)) * 0.3
    template = rng.normal(size=(n_v, 3)) * 0.4
    k = 3
    skin_index = np.stack([rng.choice(n_j, size=k, replace=False) for _ in range(n_v)])
    skin_weight = rng.random((n_v, k)) + 0.05
    skin_weight[:5, 1:] = 0.0  # some vertices bound to a single bone
    skin_weight /= skin_weight.sum(axis=1, keepdims=True)
    expr_vertices = np.arange(10, 30)
    axis = heads[3] - heads[2]
    axis /= np.linalg.norm(axis)
    share = 0.5 * np.outer(axis, axis)
    kp = KeypointGroup(
        names=("a", "b", "c", "d"),
        vertex_kp=np.array([0, 0, 1, 3]),
        vertex_index=np.array([12, 40, 3, 20]),
        vertex_weight=np.array([0.5, 0.5, 1.0, 0.7]),
        joint_kp=np.array([2, 3, 2]),
        joint_index=np.array([6, 3, 0]),
        joint_weight=np.array([1.0, 0.3, 0.0]),
    )
    kp2 = KeypointGroup(
        names=("e",),
        vertex_kp=np.array([0]),
        vertex_index=np.array([25]),
        vertex_weight=np.array([1.0]),
        joint_kp=np.zeros(0, np.int64),
        joint_index=np.zeros(0, np.int64),
        joint_weight=np.zeros(0),
    )
    return BodyModel(
        name="synthetic",
        source="tests",
        joint_names=tuple(f"j{i}" for i in range(n_j)),
        parents=parents,
        template=template,
        faces=rng.integers(0, n_v, size=(30, 3)),
        uv=rng.random((50, 2)),
        uv_faces=rng.integers(0, 50, size=(30, 3)),
        shape_basis=rng.normal(size=(n_v, 3, n_s)) * 0.02,
        joints_template=heads,
        joints_shape_basis=rng.normal(size=(n_j, 3, n_s)) * 0.02,
        expr_names=tuple(f"e{i}" for i in range(n_e)),
        expr_vertices=expr_vertices,
        expr_basis=rng.normal(size=(len(expr_vertices), 3, n_e)) * 0.01,
        skin_index=skin_index,
        skin_weight=skin_weight,
        keypoints={"body": kp, "face": kp2},
        joint_groups={"body": (0, 1, 2, 4, 5), "hand": (6, 7), "all": tuple(range(n_j))},
        coupling_dst=np.array([3, 2, 7]),
        coupling_src=np.array([2, 2, 6]),
        coupling_matrix=np.stack([share, -share, 0.8 * np.eye(3)]),
        prior={
            "body": PriorBlock(
                joints=np.array([1, 2]), mu=np.full(6, 0.1), A=np.diag(np.arange(1.0, 7.0))
            )
        },
        limit_frames=np.broadcast_to(np.eye(3), (n_j, 3, 3)).copy(),
        limit_lower=np.full((n_j, 3), -1.0),
        limit_upper=np.full((n_j, 3), 1.0),
    )


@pytest.fixture
def model() -> BodyModel:
    return make_model()
