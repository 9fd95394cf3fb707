"""Stature: the shape prior's adult centre and ``--height``."""

from __future__ import annotations

import numpy as np
import pytest

from monocap.body import load_body_model
from monocap.errors import UsageError
from monocap.fit import synthetic
from monocap.fit.frame import FitSettings
from monocap.fit.shape import estimate_shape
from monocap.fit.stature import (
    ADULT_STATURE_M,
    shape_centre,
    stature,
    stature_gradient,
    with_stature,
)
from monocap.pipeline import FitOptions

INTR = (1000.0, 1000.0, 640.0, 360.0)
SIZE = (1280, 720)


@pytest.fixture(scope="module")
def default():
    from monocap.fit.model import KeypointModel

    model = load_body_model()
    return model, KeypointModel(model)


def test_centre_is_an_adult_of_mean_stature(default):
    model, _ = default
    assert stature(model, np.zeros(model.n_shape)) > 1.8  # the template
    centre = shape_centre(model)
    assert abs(stature(model, centre) - ADULT_STATURE_M) < 1e-4
    assert np.count_nonzero(centre) == 1  # only the stature component moves
    assert abs(stature(model, shape_centre(model, 1.9)) - 1.9) < 1e-4


def test_stature_gradient_matches_differences(default):
    model, _ = default
    phi = np.random.default_rng(0).normal(size=model.n_shape) * 0.3
    g = stature_gradient(model, phi)
    h = 1e-4
    for c in (0, 1, 4):
        e = np.eye(model.n_shape)[c] * h
        num = (stature(model, phi + e) - stature(model, phi - e)) / (2 * h)
        assert abs(num - g[c]) < 1e-3
    assert abs(stature(model, with_stature(model, phi, 1.62)) - 1.62) < 1e-4


def test_height_fixes_the_estimated_stature(default):
    model, km = default
    from monocap.body.model import BodyParams

    truth_phi = with_stature(model, np.zeros(model.n_shape), 1.58)
    frames = {}
    for i in range(3):
        p = BodyParams.zeros(model).replace(t=np.array([0.0, 0.2, 3.0 + 0.3 * i]), phi=truth_phi)
        frames[i] = synthetic.synthetic_measurements(
            km, p, INTR, np.random.default_rng(i), noise_px=2.0, noise_deg=10.0
        )
    free = estimate_shape(km, frames, INTR, SIZE, FitSettings())
    given = estimate_shape(km, frames, INTR, SIZE, FitSettings(height=1.58))
    assert abs(stature(model, given.phi) - 1.58) < 0.005
    # Without it, the strong default prior holds the stature near the adult centre.
    assert abs(stature(model, free.phi) - ADULT_STATURE_M) < 0.08


def test_height_is_validated():
    with pytest.raises(UsageError):
        FitOptions(height=3.5)
    with pytest.raises(ValueError):
        FitSettings(height=0.1)
    assert FitOptions(height=1.8).height == 1.8


def test_an_implausible_estimate_gives_way_to_the_centre(default, monkeypatch):
    """Past PLAUSIBLE_SD from the prior's centre the estimate is the detections' error: the
    centre is used, with no frames and the reason. Here the limit is made tiny so that a
    normal estimate (about 0.1-1 from the centre) crosses it."""
    from monocap.body.model import BodyParams
    from monocap.fit import shape as shape_module

    model, km = default
    phi = with_stature(model, np.zeros(model.n_shape), 1.62)
    p = BodyParams.zeros(model).replace(t=np.array([0.0, 0.2, 3.0]), phi=phi)
    frames = {0: synthetic.synthetic_measurements(km, p, INTR, np.random.default_rng(0))}
    normal = estimate_shape(km, frames, INTR, SIZE, FitSettings())
    assert normal.frames == (0,) and normal.fallback == ""
    monkeypatch.setattr(shape_module, "PLAUSIBLE_SD", 1e-6)
    est = estimate_shape(km, frames, INTR, SIZE, FitSettings(height=1.62))
    assert est.frames == () and est.fallback == "implausible estimate"
    assert np.allclose(est.phi, shape_centre(model, 1.62))
