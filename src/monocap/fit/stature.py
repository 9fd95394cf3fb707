"""Stature: the body's standing height, the centre of the shape prior, and ``--height``.

Stature is the vertical extent of the rest mesh (soles to the top of the head), metres. The
default model's template is 1.84 m tall, taller than most adults; a prior centred there puts
every person too tall, hence (one camera cannot tell size from distance) too far. The shape
prior R^phi is therefore centred on :func:`shape_centre`: the template moved along shape
component 0 (the default model's stature direction, 0.32 m per unit; the other components
change stature by under 1 cm) to :data:`ADULT_STATURE_M`, or to the user's ``--height``.

ADULT_STATURE_M = 1.70 m is the mean of men's and women's mean adult stature in high-income
countries, about 1.77 m and 1.64 m (NCD Risk Factor Collaboration, "A century of trends in
adult human height", eLife 5:e13410, 2016: adults born in 1996); the world means (1.71 m and
1.59 m) would give 1.65 m. With ``--height`` the shape estimate gets the residual
``sqrt(w) (stature(phi) - height)`` (:data:`HEIGHT_WEIGHT`), linearised at each step through
the two vertices that bound the mesh (:func:`stature_gradient`).
"""

from __future__ import annotations

import numpy as np

from monocap.body import BodyModel, rest_vertices

ADULT_STATURE_M = 1.70
HEIGHT_RANGE_M = (0.5, 2.5)  # what --height accepts
# 1 cm off costs 100 (paper units): as much as 10 px of 2D error on one keypoint, far above
# what the shape's other terms can pay for.
HEIGHT_WEIGHT = 1e6


def stature(model: BodyModel, phi: np.ndarray) -> float:
    """Soles to the top of the head of the rest mesh with shape ``phi (S,)``, metres."""
    y = rest_vertices(model, np.asarray(phi, dtype=np.float64))[:, 1]
    return float(y.max() - y.min())


def stature_gradient(model: BodyModel, phi: np.ndarray) -> np.ndarray:
    """``d stature / d phi (S,)`` at ``phi``, through the lowest and highest rest vertices."""
    y = rest_vertices(model, np.asarray(phi, dtype=np.float64))[:, 1]
    sole, top = int(np.argmax(y)), int(np.argmin(y))  # y points down
    return model.shape_basis[sole, 1] - model.shape_basis[top, 1]


def with_stature(model: BodyModel, phi: np.ndarray, height: float, axis: int = 0) -> np.ndarray:
    """``phi`` moved along component ``axis`` until its stature is ``height`` metres."""
    phi = np.array(phi, dtype=np.float64)
    if model.n_shape == 0:
        return phi
    for _ in range(5):  # a few Newton steps: linear but for the bounding vertices changing
        g = stature_gradient(model, phi)[axis]
        miss = stature(model, phi) - height
        if abs(miss) < 1e-5 or abs(g) < 1e-9:
            break
        phi[axis] -= miss / g
    return phi


def stature_axis(model: BodyModel) -> int:
    """The shape component that changes stature most (0 for the default model)."""
    if model.n_shape == 0:
        return 0
    return int(np.argmax(np.abs(stature_gradient(model, np.zeros(model.n_shape)))))


# Per model (by identity, as models are frozen and live for a whole run) and height.
_CENTRES: dict[tuple[int, str, float], np.ndarray] = {}


def shape_centre(model: BodyModel, height: float | None = None) -> np.ndarray:
    """The shape prior's centre ``(S,)``: the template moved along :func:`stature_axis` to
    ``height`` metres (default :data:`ADULT_STATURE_M`), read-only."""
    h = round(ADULT_STATURE_M if height is None else float(height), 6)
    key = (id(model), model.name, h)
    if key not in _CENTRES:
        out = with_stature(model, np.zeros(model.n_shape), h, stature_axis(model))
        out.flags.writeable = False
        _CENTRES[key] = out
    return _CENTRES[key]
