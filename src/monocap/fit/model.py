"""The body model as the fitter sees it: stacked keypoint groups and cached Jacobian plans."""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence

import numpy as np

from monocap.body import BodyModel, BodyParams, posed_joints
from monocap.body import keypoints as bk
from monocap.fit.objective import ModelKeypoints
from monocap.skeleton import KEYPOINT_GROUPS, Group


def model_digest(model: BodyModel) -> str:
    """16 hex digits identifying what the fit depends on in ``model`` (for fingerprints):
    rig, rest shapes, keypoint definitions, joint groups, coupling and priors."""
    h = hashlib.sha256(model.name.encode())
    arrays = [
        model.parents,
        model.template,
        model.joints_template,
        model.joints_shape_basis,
        model.shape_basis,
        model.expr_vertices,
        model.expr_basis,
        model.skin_index,
        model.skin_weight,
        model.coupling_dst,
        model.coupling_src,
        model.coupling_matrix,
    ]
    for g in sorted(model.keypoints):
        kp = model.keypoints[g]
        arrays += [
            kp.vertex_kp,
            kp.vertex_index,
            kp.vertex_weight,
            kp.joint_kp,
            kp.joint_index,
            kp.joint_weight,
        ]
    for g in sorted(model.prior):
        arrays += [model.prior[g].joints, model.prior[g].mu, model.prior[g].A]
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr(sorted(model.joint_groups.items())).encode())
    return h.hexdigest()[:16]


class KeypointModel:
    """A :class:`BodyModel` with the keypoint groups of ``KEYPOINT_GROUPS`` it has, stacked.

    Building a Jacobian plan costs index work, so plans are kept per parameter layout.
    """

    def __init__(self, model: BodyModel, groups: Sequence[str] | None = None) -> None:
        self.model = model
        wanted = KEYPOINT_GROUPS if groups is None else tuple(Group.parse(g) for g in groups)
        self.groups = tuple(g for g in wanted if g in model.keypoints)
        self.points = bk.point_set(model, self.groups)
        self.slices: dict[str, slice] = {}
        start = 0
        for g in self.groups:
            n = len(model.keypoints[g].names)
            self.slices[g] = slice(start, start + n)
            start += n
        self._plans: dict[bk.ParamLayout, bk.JacobianPlan] = {}

    def layout(
        self,
        joint_groups: Sequence[str],
        translation: bool = True,
        shape: bool = False,
        expression: bool = False,
        with_parents: bool = False,
    ) -> bk.ParamLayout:
        """Free the joints of ``joint_groups`` (and, ``with_parents``, the joint each group
        hangs from, e.g. a hand's wrist), t, all of phi and/or all of sigma."""
        lay = bk.free_layout(self.model, tuple(joint_groups), translation, shape, expression)
        if not with_parents:
            return lay
        members = set(lay.joints)
        extra = sorted(
            {
                int(self.model.parents[j])
                for j in lay.joints
                if self.model.parents[j] >= 0 and self.model.parents[j] not in members
            }
        )
        return dataclasses.replace(lay, joints=tuple(extra) + lay.joints)

    def evaluate(self, params: BodyParams, layout: bk.ParamLayout) -> ModelKeypoints:
        """Keypoints (K, 3) metres and d keypoints / d x (K, 3, N) for ``layout``."""
        if layout.size == 0:
            pts = self.keypoints(params)
            return ModelKeypoints(pts, self.slices, np.zeros((len(pts), 3, 0)))
        drop = 0
        solve_layout = layout
        if not layout.joints:
            # Jacobian plans need a free joint: solve with the root's columns, then drop them.
            root = int(np.flatnonzero(self.model.parents < 0)[0])
            solve_layout = dataclasses.replace(layout, joints=(root,))
            drop = 3
        plan = self._plans.get(solve_layout)
        if plan is None:
            plan = bk.JacobianPlan.build(self.model, self.points, solve_layout)
            self._plans[solve_layout] = plan
        pts, jac = bk.points_and_jacobian(self.model, params, plan)
        return ModelKeypoints(pts, self.slices, jac[:, :, drop:])

    def keypoints(self, params: BodyParams) -> np.ndarray:
        """Keypoints (K, 3) metres, camera coordinates, without derivatives."""
        return bk.points_forward(self.model, params, self.points)

    def joints(self, params: BodyParams) -> np.ndarray:
        """Posed joint heads (J, 3) metres, camera coordinates."""
        return posed_joints(self.model, params)
