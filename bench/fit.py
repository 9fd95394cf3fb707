"""Per-frame fitting speed and accuracy on the default body model, synthetic measurements.

A 12-frame sequence of slowly moving poses drawn from the model's prior (half its spread),
3.5 m from a 1280 x 720 camera, measured with 2 px keypoint noise and 5 degree POF tilts,
body + hands + feet + face. Each frame after the first is warm-started from the previous
fit (the shipped path); the same objective and stages are then solved with scipy's
finite-difference Jacobians instead of the analytic one, for the ratio, and the default
with scipy's MINPACK (the LM implementation fit used before, monocap.fit.lm) in place
of our Cholesky-step LM, for that ratio. Times are CPU time of this process
(``time.process_time``, all its threads summed), so they stand for one core and hold when
other jobs share the machine; both LMs run on one BLAS thread (io.threads).
"""

from __future__ import annotations

import time

import numpy as np

from monocap.body import load_body_model
from monocap.body.model import BodyParams
from monocap.fit import synthetic
from monocap.fit.init import initial_params
from monocap.fit.model import KeypointModel
from monocap.fit.objective import build_problem
from monocap.fit.pose_prior import with_pose_prior
from monocap.fit.solver import default_stages, fit_frame
from monocap.io.threads import blas_threads

INTR = (1000.0, 1000.0, 640.0, 360.0)
N_FRAMES = 12


def _sequence(model, seed: int = 0) -> list[BodyParams]:
    rng = np.random.default_rng(seed)
    base = BodyParams.zeros(model)
    theta = np.zeros_like(base.theta)
    drift = np.zeros_like(base.theta)
    for block in model.prior.values():
        for arr, spread in ((theta, 0.5), (drift, 0.05)):
            z = rng.normal(size=block.A.shape[0]) * spread
            arr[block.joints] = np.linalg.lstsq(block.A, z, rcond=None)[0].reshape(-1, 3)
        theta[block.joints] += block.mu.reshape(-1, 3)
    theta[model.joint_groups["root"][0]] = (0.1, 0.3, -0.05)
    sigma = np.clip(rng.normal(size=model.n_expr) * 0.3, 0.0, 1.0)
    return [
        base.replace(theta=theta + k * drift, t=np.array([0.1 + 0.01 * k, 0.15, 3.5]), sigma=sigma)
        for k in range(N_FRAMES)
    ]


def _run(
    km, truths, jacobian: str, prior: str = "anatomical", method: str = "normal"
) -> tuple[list[float], list[float], int]:
    """Per-frame seconds (warm frames), root-aligned MPJPE (m) and residual evaluations;
    ``prior``: the pose prior (monocap.fit.pose_prior); ``method``: the LM (monocap.fit.lm)."""
    model = km.model
    stages = default_stages(tuple(model.joint_groups))
    used = sorted({int(j) for b in model.prior.values() for j in b.joints} | {0})
    times, errs, nfev = [], [], 0
    previous, costs = None, None
    for k, truth in enumerate(truths):
        meas = synthetic.synthetic_measurements(
            km, truth, INTR, np.random.default_rng(k), noise_px=2.0, noise_deg=5.0
        )
        problem = build_problem(meas, INTR, model.prior, (1280, 720))
        problem = with_pose_prior(problem, model, prior)
        t0 = time.process_time()
        init = previous if previous is not None else initial_params(km, meas, INTR)
        fit = fit_frame(
            problem,
            km,
            init,
            stages,
            warm=previous is not None,
            jacobian=jacobian,
            previous_costs=costs,
            method=method,
        )
        dt = time.process_time() - t0
        if previous is not None:
            times.append(dt)
            nfev += sum(s.nfev for s in fit.stages)
        previous, costs = fit.params, {s.name: s.cost for s in fit.stages}
        a, b = km.joints(truth), km.joints(fit.params)
        errs.append(float(np.linalg.norm((a - a[0]) - (b - b[0]), axis=1)[used].mean()))
    return times, errs, nfev


def _lifter_ms(km, truths) -> float:
    """Median CPU ms of one lifter window (monocap.lift: normalisation, network, rotation back)
    on the sequence's projected body and foot keypoints, as fit runs it per frame."""
    from monocap.lift import Lifter

    lifter = Lifter()
    sl = km.slices
    rows = np.r_[sl["body"], sl["L_foot"], sl["R_foot"]]
    uv = []
    for truth in truths:
        pts = km.keypoints(truth)[rows]
        uv.append(
            np.stack(
                [
                    INTR[0] * pts[:, 0] / pts[:, 2] + INTR[2],
                    INTR[1] * pts[:, 1] / pts[:, 2] + INTR[3],
                ],
                -1,
            )
        )
    uv = np.asarray(uv)
    times = []
    for k in range(len(truths) - lifter.window + 1):
        win = uv[k : k + lifter.window]
        t0 = time.process_time()
        lifter.lift(win, np.ones(win.shape[:2]), INTR)
        times.append(time.process_time() - t0)
    return 1000 * float(np.median(times[1:]))


def run() -> list[str]:
    import scipy.optimize  # noqa: F401  (loaded before blas_threads, which sees only what is)

    with blas_threads(1):  # as fit runs (monocap.pipeline.fit)
        return _measure()


def _measure() -> list[str]:
    model = load_body_model()
    km = KeypointModel(model)
    truths = _sequence(model)
    _run(km, truths[:2], "analytic")  # warm caches (Jacobian plans) before timing
    t_a, e_a, n_a = _run(km, truths, "analytic")
    t_f, e_f, n_f = _run(km, truths, "finite")
    # The two LMs alternate, three runs each, so that load changes hit both alike.
    runs: dict[str, list] = {"normal": [], "minpack": []}
    for _ in range(3):
        for method, got in runs.items():
            got.append(_run(km, truths, "analytic", "learned", method))
    t_l = [min(ts) for ts in zip(*(r[0] for r in runs["normal"]), strict=True)]
    t_m = [min(ts) for ts in zip(*(r[0] for r in runs["minpack"]), strict=True)]
    _, e_l, n_l = runs["normal"][0]
    _, e_m, n_m = runs["minpack"][0]
    ms_a, ms_f = 1000 * float(np.median(t_a)), 1000 * float(np.median(t_f))
    ms_l, ms_m = 1000 * float(np.median(t_l)), 1000 * float(np.median(t_m))
    return [
        "## fit: per-frame LM on the default body model",
        "",
        f"{N_FRAMES} frames, body + hands + feet + face ({model.n_joints} joints, "
        f"{model.n_expr} expressions), 2 px / 5 deg noise, warm-started from the previous "
        "frame; median over the warm frames.",
        "",
        "| Jacobian | CPU ms per frame | LM residual evaluations per frame (FD ones not counted) "
        "| MPJPE mm (root-aligned) |",
        "|---|---|---|---|",
        f"| analytic, `--pose-prior anatomical` | {ms_a:.1f} | {n_a / len(t_a):.0f} | "
        f"{1000 * np.mean(e_a):.1f} |",
        f"| finite differences | {ms_f:.1f} | {n_f / len(t_f):.0f} | {1000 * np.mean(e_f):.1f} |",
        f"| analytic, `--pose-prior learned` (default) | {ms_l:.1f} | {n_l / len(t_l):.0f} | "
        f"{1000 * np.mean(e_l):.1f} |",
        f"| the default with scipy's MINPACK LM | {ms_m:.1f} | {n_m / len(t_m):.0f} | "
        f"{1000 * np.mean(e_m):.1f} |",
        "",
        f"Our LM (Cholesky steps) / MINPACK, CPU per warm frame: {ms_l / ms_m:.2f} (the fastest "
        "of 3 alternating runs per frame, then the median); the same evaluations in all, "
        f"{n_l} against {n_m}, and MPJPE within {1000 * abs(np.mean(e_l) - np.mean(e_m)):.3f} mm.",
        "",
        f"Analytic is {ms_f / ms_a:.1f}x faster than finite differences on the same objective. "
        "(The poses are drawn from the anatomical prior, which the learned one finds "
        "unusual: its MPJPE here says nothing of its accuracy, docs/fit.md does.)",
        "",
        f"The lifter (`--pof-source lifter` or `both`, docs/lifter.md) adds "
        f"{_lifter_ms(km, truths):.2f} CPU ms per frame (one window: normalisation, network, "
        "rotation back).",
    ]


if __name__ == "__main__":
    print("\n".join(run()))
