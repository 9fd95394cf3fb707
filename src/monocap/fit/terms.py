"""The named residual terms of the fitting objective (the paper's equations 4-10).

Every term is a pure function returning a :class:`Residual`: a residual vector ``r`` and
its Jacobian ``J`` wrt the packed free parameters (N,). Terms on 3D points receive the
points (K, 3) and their Jacobian ``d_points`` (K, 3, N) from the body model, and chain it
with their own (block-diagonal) derivative wrt the points. ``scipy.optimize.least_squares``
minimises ``0.5 * sum(r**2)``; each term's value, as the paper writes it, is ``sum(r**2)``.

Units and the paper's weights (its appendix "Implementation Details")
-------------------------------------------------------------------
The paper's 2D terms are squared pixel distances with weight 1, its POF terms
``w (1 - P_hat . P)`` with ``w = 22500`` (body) and ``2500`` (hands): a POF error of 8
degrees (1 - cos = 0.01) costs as much as a 15 px keypoint error on the body. Pixels depend
on how large the person is in the image, so we measure 2D errors in *reference pixels*:
``px * REF_BOX_PX / box_px``, where ``box_px`` is the person's box size (the larger side of
the box around the confident body keypoints) and ``REF_BOX_PX = 368`` is the side of the
paper's network input crop, into which the person's box is scaled. For a person whose box
is 368 px our residuals equal the paper's pixels, and the paper's weights keep their
balance at any resolution. Keypoint confidences in [0, 1] multiply each squared residual
(OpenPose-style weighting); missing measurements (confidence 0 or NaN) drop their rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monocap.body.mixture import PoseMixture, mixture_residuals
from monocap.fit.projection import Projection

REF_BOX_PX = 368.0


@dataclass(frozen=True)
class Weights:
    """Balancing weights, in the paper's units (see the module docstring)."""

    keypoints_body: float = 1.0
    keypoints_hand: float = 1.0
    keypoints_foot: float = 1.0
    keypoints_face: float = 1.0
    pof_body: float = 22500.0
    pof_hand: float = 2500.0
    prior_body: float = 200.0
    prior_hand: float = 10.0
    # The learned mixture's Mahalanobis distance is in the same units as the anatomical
    # Gaussian's (squared standard deviations) but its spread is the real one, several times
    # tighter; the weight was chosen on validation subjects (docs/fit.md, "Pose prior").
    prior_learned: float = 50.0
    # The paper's w^phi = 0.01 is for Adam's shape coefficients; ours are the body model's,
    # normalised to unit variance over Anny's phenotypes. At 0.01 the overall size, which
    # monocular data hardly sees (a larger person further away projects almost the same),
    # drifted by 30 % under 1 px noise in our synthetic tests. With the default detector
    # (POFs 10-15 degrees off, against the 22500 the paper's weight assumes) even 1.0 let
    # the sequence's shape run to |phi| = 35 and body MPJPE to 142 mm on a synthetic
    # gesture clip; 1000 keeps |phi| under 0.5 and gave 88 mm there, 48 mm (from 70) on a
    # walk (the mean shape: 82 mm; the true one: 77 mm). See docs/fit.md.
    shape: float = 1000.0
    expression: float = 100.0
    # Weight of the assumed vertical torso/leg directions for upper-body-only frames,
    # relative to a detected POF of confidence 1; the paper gives no figure, and a smaller
    # value lets the real hips (when half visible) still pull.
    vertical_assumption: float = 0.5


@dataclass(frozen=True)
class Residual:
    """One term's residuals ``r`` (M,) and Jacobian ``jac`` (M, N) wrt the free parameters."""

    name: str
    r: np.ndarray
    jac: np.ndarray

    @property
    def value(self) -> float:
        """The term's value as the paper writes it: the sum of squared residuals."""
        return float(self.r @ self.r)


def valid_weights(conf: np.ndarray, *values: np.ndarray) -> np.ndarray:
    """Confidences (K,) with NaN measurements and negative confidences set to zero."""
    c = np.asarray(conf, dtype=np.float64)
    ok = c > 0  # False for NaN too
    for v in values:
        ok &= np.isfinite(v.reshape(len(c), -1)).all(axis=1)
    return np.where(ok, c, 0.0)


def keypoints_2d(
    name: str,
    proj: Projection,
    d_points: np.ndarray,
    d_zref: np.ndarray,
    detected: np.ndarray,
    conf: np.ndarray,
    box_px: float,
    weight: float,
) -> Residual:
    """2D term: ``weight * sum_k c_k * ||(uv_k - j_k) * REF_BOX_PX / box_px||^2``.

    ``proj`` holds the model keypoints' projection (K, 2) pixels and its derivatives;
    ``d_points`` (K, 3, N) d X / d params; ``d_zref`` (N,) d z_ref / d params (weak
    perspective only); ``detected`` (K, 2) float, pixels; ``conf`` (K,) in [0, 1].
    """
    c = valid_weights(conf, detected)
    keep = np.flatnonzero(c > 0)
    n = d_points.shape[2]
    if keep.size == 0:
        return Residual(name, np.zeros(0), np.zeros((0, n)))
    s = np.sqrt(weight * c[keep]) * (REF_BOX_PX / box_px)  # (k,)
    r = s[:, None] * (proj.uv[keep] - detected[keep])  # (k, 2)
    jac = np.einsum("kab,kbn->kan", proj.d_points[keep], d_points[keep])
    jac += proj.d_zref[keep][:, :, None] * d_zref[None, None, :]
    jac *= s[:, None, None]
    return Residual(name, r.reshape(-1), jac.reshape(len(r) * r.shape[1], n))


def unit_directions(points: np.ndarray, parts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors parent -> child (P, 3) of ``parts`` (P, 2), and the bone lengths (P,) m."""
    d = points[parts[:, 1]] - points[parts[:, 0]]
    length = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    return d / length[:, None], length


def pof(
    name: str,
    points: np.ndarray,
    d_points: np.ndarray,
    parts: np.ndarray,
    target: np.ndarray,
    conf: np.ndarray,
    weight: float,
) -> Residual:
    """POF term ``weight * sum_p c_p (1 - P_hat_p . P_p)`` as a least-squares residual.

    For unit vectors ``||P - P_hat||^2 = 2 (1 - P_hat . P)``, so the residual
    ``sqrt(weight * c_p / 2) * (P_p - P_hat_p)`` (3 rows per part) has the same value and
    the same minimum while staying smooth at the optimum. ``points`` (K, 3) metres,
    ``d_points`` (K, 3, N), ``parts`` (P, 2) keypoint indices, ``target`` (P, 3) directions
    (normalised here), ``conf`` (P,).
    """
    c = valid_weights(conf, target)
    t_norm = np.sqrt(np.einsum("pa,pa->p", target, target))  # NaN rows have c = 0 already
    c = np.where(t_norm > 1e-6, c, 0.0)
    keep = np.flatnonzero(c > 0)
    n = d_points.shape[2]
    if keep.size == 0:
        return Residual(name, np.zeros(0), np.zeros((0, n)))
    pp = parts[keep]
    u, length = unit_directions(points, pp)
    hat = target[keep] / t_norm[keep, None]
    s = np.sqrt(weight * c[keep] / 2.0)
    r = s[:, None] * (u - hat)
    # d u / d d = (I - u u^T) / |d|, chained with d d / d params = dX_child - dX_parent.
    du = (np.eye(3)[None] - u[:, :, None] * u[:, None, :]) / length[:, None, None]
    dd = d_points[pp[:, 1]] - d_points[pp[:, 0]]
    jac = np.einsum("pab,pbn->pan", du, dd) * s[:, None, None]
    return Residual(name, r.reshape(-1), jac.reshape(len(r) * r.shape[1], n))


def gaussian_prior(
    name: str,
    x: np.ndarray,
    d_x: np.ndarray,
    mean: np.ndarray,
    matrix: np.ndarray,
    weight: float,
) -> Residual:
    """Pose prior ``weight * ||A (x - mu)||^2``: ``x`` (n,), ``d_x`` (n, N), ``matrix`` (m, n)."""
    s = np.sqrt(weight)
    return Residual(name, s * (matrix @ (x - mean)), s * (matrix @ d_x))


def mixture_prior(
    name: str, mix: PoseMixture, x: np.ndarray, d_x: np.ndarray, weight: float
) -> Residual:
    """Learned pose prior ``weight * E(x)`` (:mod:`monocap.body.mixture`): ``x`` (D,) the
    mixture joints' thetas, ``d_x`` (D, N) their derivative wrt the free parameters."""
    r, jac, _ = mixture_residuals(mix, x)
    s = np.sqrt(weight)
    return Residual(name, s * r, s * (jac @ d_x))


def l2(name: str, x: np.ndarray, d_x: np.ndarray, weight: float) -> Residual:
    """Regulariser ``weight * ||x||^2`` (R^phi, R^sigma): ``x`` (n,), ``d_x`` (n, N)."""
    s = np.sqrt(weight)
    return Residual(name, s * x, s * d_x)


def stack(residuals: list[Residual], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate residuals into one vector (M,) and Jacobian (M, N)."""
    if not residuals:
        return np.zeros(0), np.zeros((0, n))
    return (
        np.concatenate([t.r for t in residuals]),
        np.concatenate([t.jac for t in residuals], axis=0),
    )
