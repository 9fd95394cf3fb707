"""The body model as the fitter sees it: stacked keypoint groups and cached Jacobian plans."""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping, Sequence

import numpy as np

from monocap.body import BodyModel, BodyParams, KeypointGroup, posed_joints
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


# Jacobian plans kept per model: one per (layout, evaluated rows) that the stages ask for
# (a few dozen on a clip; a plan costs a few milliseconds to build and ~100 KB).
MAX_PLANS = 64


class KeypointModel:
    """A :class:`BodyModel` with the keypoint groups of ``KEYPOINT_GROUPS`` it has, stacked.

    ``detector``: per group, the detector's own keypoints on this model
    (:mod:`monocap.fit.detector_points`), which the 2D terms then use in place of the
    model's (``ModelKeypoints.slices_2d``); they are solved as extra rows after the model's
    keypoints, which alone are what :meth:`keypoints` returns and fit writes.
    Building a Jacobian plan costs index work, so plans are kept per parameter layout.
    """

    def __init__(
        self,
        model: BodyModel,
        groups: Sequence[str] | None = None,
        detector: Mapping[str, KeypointGroup] | None = None,
    ) -> None:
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
        self.detector = {g: kp for g, kp in (detector or {}).items() if g in self.slices}
        self.slices_2d: dict[str, slice] = dict(self.slices)
        extra = {}
        for g, kp in self.detector.items():
            if len(kp.names) != len(model.keypoints[g].names):
                raise ValueError(f"detector keypoints of {g}: {len(kp.names)} points")
            extra[f"detector/{g}"] = kp
            self.slices_2d[g] = slice(start, start + len(kp.names))
            start += len(kp.names)
        if extra:
            view = dataclasses.replace(model, keypoints={**model.keypoints, **extra})
            self.solve_points = bk.point_set(view, (*self.groups, *extra))
        else:
            self.solve_points = self.points
        self._plans: dict[tuple[bk.ParamLayout, tuple[int, ...] | None], bk.JacobianPlan] = {}
        self._subsets: dict[tuple[int, ...], bk.PointSet] = {}
        # The latest rest pose per point set, keyed by its phi and sigma: a stage that does
        # not solve them asks for the same one at every evaluation.
        self._rest: dict[tuple[int, ...] | None, tuple[bytes, bk.RestPose]] = {}

    @property
    def detector_digest(self) -> str | None:
        """16 hex digits of the detector keypoint definitions in use; None without them."""
        if not self.detector:
            return None
        h = hashlib.sha256()
        for g in sorted(self.detector):
            kp = self.detector[g]
            h.update(g.encode())
            for a in (kp.vertex_kp, kp.vertex_index, kp.vertex_weight):
                h.update(np.ascontiguousarray(a).tobytes())
            for a in (kp.joint_kp, kp.joint_index, kp.joint_weight):
                h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]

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
        """Keypoints (K, 3) metres and d keypoints / d x (K, 3, N) for ``layout``; K counts
        the detector's rows after the model's."""
        if layout.size == 0:
            pts = bk.points_forward(self.model, params, self.solve_points)
            return ModelKeypoints(pts, self.slices, np.zeros((len(pts), 3, 0)), self.slices_2d)
        pts, jac = self.evaluate_rows(params, layout, None)
        return ModelKeypoints(pts, self.slices, jac, self.slices_2d)

    def evaluate_rows(
        self, params: BodyParams, layout: bk.ParamLayout, rows: tuple[int, ...] | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints ``rows`` (increasing indices of the stacked keypoints, the detector's
        after the model's; None: all) (R, 3) metres and their d / d x (R, 3, N) for
        ``layout`` (N > 0), equal to those rows of :meth:`evaluate`'s."""
        drop = 0
        solve_layout = layout
        if not layout.joints:
            # Jacobian plans need a free joint: solve with the root's columns, then drop them.
            root = int(np.flatnonzero(self.model.parents < 0)[0])
            solve_layout = dataclasses.replace(layout, joints=(root,))
            drop = 3
        plan = self._plans.get((solve_layout, rows))
        if plan is None:
            if len(self._plans) >= MAX_PLANS:  # the oldest goes
                self._plans.pop(next(iter(self._plans)))
            plan = bk.JacobianPlan.build(self.model, self._point_rows(rows), solve_layout)
            self._plans[(solve_layout, rows)] = plan
        key = np.asarray(params.phi, float).tobytes() + np.asarray(params.sigma, float).tobytes()
        got = self._rest.get(rows)
        if got is None or got[0] != key:
            got = (key, bk.rest_pose(self.model, plan.points, params.phi, params.sigma))
            self._rest[rows] = got
        pts, jac = bk.points_and_jacobian(self.model, params, plan, got[1])
        return pts, jac[:, :, drop:]

    def _point_rows(self, rows: tuple[int, ...] | None) -> bk.PointSet:
        if rows is None:
            return self.solve_points
        if rows not in self._subsets:
            if len(self._subsets) >= MAX_PLANS:
                old = next(iter(self._subsets))
                self._subsets.pop(old)
                self._rest.pop(old, None)
            self._subsets[rows] = bk.subset(self.model, self.solve_points, rows)
        return self._subsets[rows]

    def keypoints(self, params: BodyParams) -> np.ndarray:
        """Keypoints (K, 3) metres, camera coordinates, without derivatives."""
        return bk.points_forward(self.model, params, self.points)

    def joints(self, params: BodyParams) -> np.ndarray:
        """Posed joint heads (J, 3) metres, camera coordinates."""
        return posed_joints(self.model, params)
