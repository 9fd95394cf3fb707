"""Body model speed: keypoints-only forward + analytic Jacobian, and full-mesh skinning.

Default model (13,718 vertices, 104 joints, S = 30, E = 52). Keypoints: all 96 (body 18,
hands 2 x 21, feet 2 x 3, face 30). Layouts: the body stage (23 joints + t), body and both
hands with shape (23 + 38 joints + t + 30 phi), and everything with expressions (+52 sigma).
The refiner case tracks 1,500 surface vertices with body + hands free. Each number is the
median of repeated calls in one process (numpy's small-array work runs on one core; the
sparse products are single-threaded in scipy).
"""

from __future__ import annotations

import time

import numpy as np

from monocap.body import (
    BodyParams,
    JacobianPlan,
    free_layout,
    load_body_model,
    point_set,
    points_and_jacobian,
    points_forward,
    skin_mesh,
    vertex_point_set,
)

GROUPS = ["body", "L_hand", "R_hand", "L_foot", "R_foot", "face"]


def _times_ms(fn, repeats: int = 200) -> tuple[float, float]:
    """(median, min) milliseconds per call; the min is what an idle core gives."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times)), 1000.0 * float(np.min(times))


def run() -> list[str]:
    model = load_body_model()
    rng = np.random.default_rng(0)
    params = BodyParams(
        theta=rng.normal(size=(model.n_joints, 3)) * 0.3,
        t=np.array([0.0, 0.0, 3.0]),
        phi=rng.normal(size=model.n_shape),
        sigma=rng.random(model.n_expr) * 0.3,
    )
    pts = point_set(model, GROUPS)
    body_pts = point_set(model, ["body"])
    surface = vertex_point_set(model, rng.choice(model.n_vertices, 1500, replace=False))
    cases = [
        ("body 18 kp, body joints + t", body_pts, free_layout(model, ("body",))),
        ("96 kp, body joints + t", pts, free_layout(model, ("body",))),
        (
            "96 kp, body + hands + t + phi",
            pts,
            free_layout(model, ("body", "L_hand", "R_hand"), shape=True),
        ),
        (
            "96 kp, body + hands + t + phi + sigma",
            pts,
            free_layout(model, ("body", "L_hand", "R_hand"), shape=True, expression=True),
        ),
        (
            "1500 vertices, body + hands + t",
            surface,
            free_layout(model, ("body", "L_hand", "R_hand")),
        ),
    ]
    lines = [
        "## Body model (default, from Anny)",
        "",
        "| call | points K | free N | median ms | min ms |",
        "|---|---:|---:|---:|---:|",
    ]
    med, low = _times_ms(lambda: points_forward(model, params, pts))
    lines.append(f"| keypoints forward only | {pts.n_points} | - | {med:.3f} | {low:.3f} |")
    for label, pset, layout in cases:
        plan = JacobianPlan.build(model, pset, layout)
        med, low = _times_ms(lambda p=plan: points_and_jacobian(model, params, p))
        lines.append(
            f"| forward + Jacobian: {label} | {pset.n_points} | {layout.size} | "
            f"{med:.3f} | {low:.3f} |"
        )
    med, low = _times_ms(lambda: skin_mesh(model, params), repeats=50)
    lines.append(f"| full mesh skinning (V = {model.n_vertices}) | - | - | {med:.3f} | {low:.3f} |")
    med, low = _times_ms(load_body_model, repeats=5)
    lines.append(f"| load default model (.npz) | - | - | {med:.1f} | {low:.1f} |")
    lines.append("")
    lines.append("Targets (issue 4): forward + Jacobian <= 1 ms, full skinning <= 10 ms.")
    return lines


if __name__ == "__main__":
    print("\n".join(run()))
