"""The sequence's shape: frame choice and joint estimation on synthetic frames."""

from __future__ import annotations

import numpy as np
from human import INTR, SIZE, random_pose

from monocap.body import rest_joints
from monocap.fit import synthetic
from monocap.fit.frame import FitSettings
from monocap.fit.shape import estimate_shape, spread_frames
from monocap.fit.stature import shape_centre
from monocap.fit.terms import Weights


def test_spread_frames_takes_the_best_of_each_block():
    conf = {i: 1.0 for i in range(12)}
    conf.update({2: 5.0, 7: 4.0, 10: 9.0, 11: 0.0})
    assert spread_frames(conf, 3) == [2, 7, 10]
    assert spread_frames({0: 1.0, 5: 2.0}, 8) == [0, 5]
    assert spread_frames({0: 0.0}, 3) == []


def _proportion_error(model, phi_true, phi_est) -> float:
    """Mean distance (m) of the rest joints after the best uniform scale (size is nearly
    unobservable from one camera; the proportions are what the frames pin down)."""
    a = rest_joints(model, phi_true)
    b = rest_joints(model, phi_est)
    a, b = a - a[0], b - b[0]
    s = np.sum(a * b) / np.sum(b * b)
    return float(np.linalg.norm(a - s * b, axis=1).mean())


def test_estimate_shape_recovers_proportions(human, km):
    phi = np.array([1.0, -0.8, 0.5, 0.7])
    frames = {}
    for i in range(4):
        truth = random_pose(human, 10 + i, scale=0.2, phi=phi)
        frames[3 * i] = synthetic.synthetic_measurements(
            km, truth, INTR, np.random.default_rng(i), noise_px=1.0, noise_deg=2.0
        )
    # Measurements this accurate (a network of the paper's kind) deserve the weak shape
    # prior; the default's strong one is for the default detector (monocap fit --shape-weight).
    settings = FitSettings(weights=Weights(shape=1.0))
    est = estimate_shape(km, frames, INTR, SIZE, settings)
    assert est.frames == (0, 3, 6, 9) and 1 <= est.rounds <= 3
    mean_err = _proportion_error(human, phi, np.zeros(4))
    err = _proportion_error(human, phi, est.phi)
    assert err < 0.25 * mean_err, (err, mean_err)
    # R^phi holds the overall size near the mean instead of letting it drift with noise.
    assert abs(est.phi[0]) < 2.0


def test_default_shape_prior_holds_noisy_shapes_near_the_mean(human, km):
    # The default detector's POFs are 10-15 degrees off: the strong default prior keeps the
    # sequence's shape plausible (|phi| small) where the weak one lets it run away.
    frames = {}
    for i in range(4):
        truth = random_pose(human, 20 + i, scale=0.2)
        frames[i] = synthetic.synthetic_measurements(
            km, truth, INTR, np.random.default_rng(i), noise_px=3.0, noise_deg=12.0
        )
    strong = estimate_shape(km, frames, INTR, SIZE, FitSettings())
    weak = estimate_shape(km, frames, INTR, SIZE, FitSettings(weights=Weights(shape=1.0)))
    # Near the prior's centre: the template moved to an adult's mean stature (fit.stature).
    centre = shape_centre(human)
    assert np.abs(strong.phi - centre).max() < 0.5
    assert np.abs(strong.phi - centre).max() < np.abs(weak.phi - centre).max()
