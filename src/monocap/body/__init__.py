"""The body model: a skinned total-body mesh (body, hands, feet, face) in pure numpy.

Public API (docs/body_model.md has the details and the file format). Import it from this
package; the modules are split along their seams: ``model`` (the dataclasses), ``forward``
(blend shapes, coupling, kinematics, skinning), ``lbs`` (the array math under them),
``keypoints`` (points and their Jacobians), ``modelfile`` (the ``.npz`` format), ``load``
(name -> model: default, Adam via ``adam``, a file) and ``prior``.

- ``load_body_model(name="default", model_dir=None) -> BodyModel``: ``"default"`` is the
  embedded model generated from Anny; ``"adam"`` reads the Monocular Total Capture release
  from ``model_dir``; a path to an ``.npz`` reads that file.
- ``BodyParams(theta (J, 3) axis-angle radians, t (3,) metres, phi (S,), sigma (E,))``;
  ``BodyParams.zeros(model)``. ``theta`` is per joint, in the world-aligned axes of the rest
  pose (SMPL/Adam convention); the root rotates about its rest head and ``t`` translates it.
- Free joints: ``model.joint_groups`` names the joints a fitter may move stage by stage
  (``"root"``, ``"torso"``, ``"head"``, ``"legs"``, ``"feet"``, ``"arms"``, ``"L_hand"``,
  ``"R_hand"``, ``"body"`` = root+torso+head+legs+feet+arms, ``"eyes"``). Joints outside them
  stay at rest or follow a coupled joint (twist bones take half their limb's twist; the toes
  follow the middle toe): ``effective_pose`` applies that linear coupling inside the model.
- ``free_layout(model, groups, translation, shape, expression) -> ParamLayout`` orders the
  free parameters as a flat vector (``pack``/``unpack``).
- ``point_set(model, ["body", "L_hand", "R_hand", "L_foot", "R_foot", "face"])`` or
  ``vertex_point_set(model, vertex_ids)``; then ``points_forward(model, params, pts) -> (K, 3)``
  and, with ``plan = JacobianPlan.build(model, pts, layout)``,
  ``points_and_jacobian(model, params, plan) -> ((K, 3), (K, 3, N))`` camera-frame metres.
- ``skin_mesh(model, params) -> (V, 3)``; ``model.faces`` (T, 3), ``model.uv`` (U, 2) and
  ``model.uv_faces`` (T, 3) for rendering and texturing.
- Pose prior: ``model.prior`` (Gaussian ``||A (theta - mu)||^2`` per body / hand), built by
  ``monocap.body.prior`` from anatomical ranges, which the model also stores
  (``limit_frames``, ``limit_lower``, ``limit_upper``: the synthetic motions keep to them).
"""

from monocap.body.forward import effective_pose, posed_joints, rest_joints, rest_vertices, skin_mesh
from monocap.body.keypoints import (
    JacobianPlan,
    ParamLayout,
    PointSet,
    free_layout,
    joint_point_set,
    point_set,
    points_and_jacobian,
    points_forward,
    vertex_point_set,
)
from monocap.body.load import load_body_model
from monocap.body.model import BodyModel, BodyParams, KeypointGroup, PriorBlock
from monocap.body.modelfile import read_body_model, save_body_model

__all__ = [
    "BodyModel",
    "BodyParams",
    "JacobianPlan",
    "KeypointGroup",
    "ParamLayout",
    "PointSet",
    "PriorBlock",
    "effective_pose",
    "free_layout",
    "joint_point_set",
    "load_body_model",
    "point_set",
    "points_and_jacobian",
    "points_forward",
    "posed_joints",
    "read_body_model",
    "rest_joints",
    "rest_vertices",
    "save_body_model",
    "skin_mesh",
    "vertex_point_set",
]
