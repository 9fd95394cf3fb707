"""Forward math on a :class:`BodyModel`: blend shapes, joint coupling, kinematics, skinning.

Pure functions on arrays; metres, radians (axis-angle), the model frame of
:class:`~monocap.body.model.BodyModel`.
"""

from __future__ import annotations

import numpy as np

from monocap.body import lbs
from monocap.body.model import BodyModel, BodyParams


def rest_vertices(
    model: BodyModel,
    phi: np.ndarray,
    sigma: np.ndarray | None = None,
    shaped: np.ndarray | None = None,
) -> np.ndarray:
    """Rest-pose vertices ``(V, 3)`` metres for shape phi (S,) and expression sigma (E,).

    ``shaped``: ``rest_vertices(model, phi)`` computed before (a sequence keeps one shape,
    and its blend reads the whole shape basis, about 10 MB, each time)."""
    verts = lbs.blend_shapes(model.template, model.shape_basis, phi) if shaped is None else shaped
    if sigma is not None and model.n_expr and np.any(sigma):
        verts = verts.copy()
        basis = model.expr_basis
        flat = basis.reshape(-1, basis.shape[-1]) @ np.asarray(sigma, dtype=np.float64)
        verts[model.expr_vertices] += flat.reshape(-1, 3)  # one product: 4x the 3-D matmul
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
    add = np.einsum("cab,cb->ca", model.coupling_matrix, theta[model.coupling_src])
    if model.coupling_dst_unique:  # one addition per entry: the same as ufunc.at, faster
        out[model.coupling_dst] += add
    else:
        np.add.at(out, model.coupling_dst, add)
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


def skin_mesh(model: BodyModel, params: BodyParams, shaped: np.ndarray | None = None) -> np.ndarray:
    """All posed vertices ``(V, 3)`` metres in the model (camera) frame; ``shaped``: see
    :func:`rest_vertices`."""
    G, w, heads = pose(model, params)
    rest = rest_vertices(model, params.phi, params.sigma, shaped)
    return lbs.skin(rest, model.weights, G, w, heads)


def posed_joints(model: BodyModel, params: BodyParams) -> np.ndarray:
    """Posed joint heads ``(J, 3)`` metres."""
    return pose(model, params)[1]
