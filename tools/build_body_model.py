"""Generate the embedded default body model ``src/monocap/data/body_default.npz`` from Anny.

Build time only: needs ``torch`` and ``anny`` (PyPI, Apache-2.0; its MakeHuman assets are
CC0), never imported by monocap at run time. Run with a venv that has them, e.g.::

    python3 -m venv /tmp/annyenv && /tmp/annyenv/bin/pip install torch anny numpy scipy
    PYTHONPATH=src /tmp/annyenv/bin/python tools/build_body_model.py

It writes the model, checks its fidelity against Anny's own posed vertices (printed, and
written to ``--report``), and stores a few reference cases that tests/body/test_default_model.py
replays without torch.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

from body_model_keypoints import pick_keypoints, segment_tips  # noqa: E402

from monocap.body import (  # noqa: E402  # noqa: E402
    BodyModel,
    BodyParams,
    lbs,
    prior,
    rest_joints,
    rest_vertices,
    save_body_model,
    skin_mesh,
)
from monocap.body.forward import pose_from_effective  # noqa: E402

log = logging.getLogger("build_body_model")

# Model frame = AXES @ Anny frame: Anny is x left, y back, z up (Blender); ours is x left,
# y down, z back, so that a zero pose faces an OpenCV camera looking along +z.
AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
PHENOTYPES = ("gender", "age", "muscle", "weight", "height", "proportions")
# The template: Anny's "young" adult anchor (age 2/3), every other phenotype at its middle.
TEMPLATE = {
    "gender": 0.5,
    "age": 2.0 / 3.0,
    "muscle": 0.5,
    "weight": 0.5,
    "height": 0.5,
    "proportions": 0.5,
}
# Random phenotypes for the shape space: uniform, ages from teenager (0.5) to old (1.0).
SAMPLE_LOW = {"age": 0.5}
N_SHAPE = 30
HEAD_WEIGHT = 20.0  # PCA weight of joint-head coordinates relative to vertex coordinates
TWIST_SHARE = 0.5  # share of a limb's twist taken by its twist bone


def load_anny():
    import anny
    import torch

    torch.set_default_dtype(torch.float64)
    return anny.Anny(facial_actions="all", skinning_method="lbs")


def blend_coefficients(m, phen: np.ndarray, facial: np.ndarray) -> np.ndarray:
    """Anny's blendshape coefficients (N, 188) for phenotypes (N, 6) and facial actions."""
    import torch

    with torch.no_grad():
        c = m._get_phenotype_blendshape_coefficients(
            torch.as_tensor(phen), torch.zeros((len(phen), 0)), torch.as_tensor(facial)
        )
    return c.numpy()


def anny_forward(m, D: np.ndarray, d0: np.ndarray, phen: np.ndarray, facial: np.ndarray):
    """Anny's posed vertices (B, V, 3), Anny frame, for local-ref rotations D (B, J, 3, 3)."""
    import torch

    T = np.tile(np.eye(4), D.shape[:2] + (1, 1))
    T[:, :, :3, :3] = D
    T[:, 0, :3, 3] = d0
    with torch.no_grad():
        out = m(
            pose_parameters=torch.as_tensor(T),
            phenotype_kwargs={k: torch.as_tensor(phen[:, i]) for i, k in enumerate(PHENOTYPES)},
            facial_actions=torch.as_tensor(facial),
        )
    return out["vertices"].numpy(), out


def template_orientations(m, phen: np.ndarray | None = None) -> np.ndarray:
    """C_c = U_c R_c^T (J, 3, 3): Anny's reference vs rest bone orientation, at the template
    (or at one phenotype (6,))."""
    import torch

    if phen is None:
        phen = np.array([TEMPLATE[k] for k in PHENOTYPES])
    _, out = anny_forward(
        m,
        np.eye(3)[None, None].repeat(m.bone_count, 1),
        np.zeros((1, 3)),
        phen[None],
        np.zeros((1, 52)),
    )
    R = out["rest_bone_poses"][0, :, :3, :3].numpy()
    U = m.reference_bone_orientations.to(torch.float64).numpy()
    return U @ np.swapaxes(R, 1, 2)


def theta_to_anny_pose(theta: np.ndarray, t: np.ndarray, C: np.ndarray, parents, head0):
    """Anny's local-ref rotations D (J, 3, 3) and root translation for our theta (J, 3), t.

    Anny skins bone c with ``G_c C_c``, ``G_c = G_p D_c``; ours with ``G'_c = G'_p R(theta_c)``,
    so ``D_c = C_p R(theta_c) C_c^T`` (exact at the template, whose C we use for every shape).
    """
    rot = lbs.rodrigues(theta @ AXES)  # model-frame axis-angle back to the Anny frame
    D = rot.copy()
    D[1:] = C[parents[1:]] @ rot[1:] @ np.swapaxes(C[1:], 1, 2)
    D[0] = rot[0] @ C[0].T
    return D, head0 + AXES.T @ t


def shape_space(m, rng: np.random.Generator, n_samples: int = 4000):
    """PCA of rest vertices and heads over random phenotypes, around the template.

    Returns template verts (V, 3), heads (J, 3), vertex basis (V, 3, S), head basis (J, 3, S)
    (Anny frame, scaled so phi ~ unit variance), and the explained variance ratio.
    """
    phen = rng.random((n_samples, len(PHENOTYPES)))
    for i, k in enumerate(PHENOTYPES):
        lo = SAMPLE_LOW.get(k, 0.0)
        phen[:, i] = lo + (1.0 - lo) * phen[:, i]
    t_phen = np.array([[TEMPLATE[k] for k in PHENOTYPES]])
    n_pb = m.blendshapes.shape[0] - 52
    W = blend_coefficients(m, phen, np.zeros((n_samples, 52)))[:, :n_pb]
    w0 = blend_coefficients(m, t_phen, np.zeros((1, 52)))[0, :n_pb]
    Bv = m.blendshapes[:n_pb].numpy().reshape(n_pb, -1)
    Bh = m.bone_heads_blendshapes[:n_pb].numpy().reshape(n_pb, -1)
    Bf = np.concatenate([Bv, np.sqrt(HEAD_WEIGHT) * Bh], axis=1)
    dW = W - w0
    M = dW.T @ dW / n_samples
    evals, Q = np.linalg.eigh(M)
    Z = (Q * np.sqrt(np.clip(evals, 0, None))) @ Q.T @ Bf
    _, s, Vt = np.linalg.svd(Z, full_matrices=False)
    basis = (Vt[:N_SHAPE] * s[:N_SHAPE, None]).T  # (D, S)
    n_v = Bv.shape[1]
    vb = basis[:n_v].reshape(-1, 3, N_SHAPE)
    hb = basis[n_v:].reshape(-1, 3, N_SHAPE) / np.sqrt(HEAD_WEIGHT)
    verts = m.template_vertices.numpy() + (w0 @ Bv).reshape(-1, 3)
    heads = m.template_bone_heads.numpy() + (w0 @ Bh).reshape(-1, 3)
    ratio = float((s[:N_SHAPE] ** 2).sum() / (s**2).sum())
    return verts, heads, vb, hb, ratio, (Bv, Bh, w0)


def project_shape(m, phen: np.ndarray, shape_data, vb: np.ndarray, hb: np.ndarray):
    """phi (N, S) of phenotypes, the least-squares fit in the PCA metric."""
    Bv, Bh, w0 = shape_data
    n_pb = len(w0)
    W = blend_coefficients(m, phen, np.zeros((len(phen), 52)))[:, :n_pb] - w0
    X = np.concatenate([W @ Bv, np.sqrt(HEAD_WEIGHT) * (W @ Bh)], axis=1)
    basis = np.concatenate(
        [vb.reshape(-1, N_SHAPE), np.sqrt(HEAD_WEIGHT) * hb.reshape(-1, N_SHAPE)]
    )
    return np.linalg.lstsq(basis, X.T, rcond=None)[0].T


def groups_and_coupling(names: list[str], heads: np.ndarray):
    """Free joint groups, and the coupling (dst, src, 3x3) of twist bones and toes."""
    j = names.index
    sides = ("L", "R")
    hand = {
        s: [
            j(n)
            for n in names
            if n.endswith("." + s) and (n.startswith("finger") or n.startswith("metacarpal"))
        ]
        for s in sides
    }
    groups = {
        "root": (j("root"),),
        "torso": tuple(j(n) for n in ("spine04", "spine03", "spine02", "spine01")),
        "head": (j("neck01"), j("head")),
        "legs": tuple(j(f"{b}.{s}") for b in ("upperleg01", "lowerleg01") for s in sides),
        "feet": tuple(j(f"{b}.{s}") for b in ("foot", "toe3-1") for s in sides),
        "arms": tuple(
            j(f"{b}.{s}") for b in ("clavicle", "upperarm01", "lowerarm01", "wrist") for s in sides
        ),
        "L_hand": tuple(hand["L"]),
        "R_hand": tuple(hand["R"]),
        "eyes": (j("eye.L"), j("eye.R")),
    }
    groups["body"] = sum((groups[g] for g in ("root", "torso", "head", "legs", "feet", "arms")), ())
    dst, src, mats = [], [], []
    for s in sides:
        for limb, twist, end in (
            ("upperarm01", "upperarm02", "lowerarm01"),
            ("lowerarm01", "lowerarm02", "wrist"),
            ("upperleg01", "upperleg02", "lowerleg01"),
            ("lowerleg01", "lowerleg02", "foot"),
        ):
            a, b = j(f"{limb}.{s}"), j(f"{twist}.{s}")
            axis = heads[j(f"{end}.{s}")] - heads[a]
            axis /= np.linalg.norm(axis)
            share = TWIST_SHARE * np.outer(axis, axis)
            dst += [b, a]
            src += [a, a]
            mats += [share, -share]
        for toe in (1, 2, 4, 5):
            dst.append(j(f"toe{toe}-1.{s}"))
            src.append(j(f"toe3-1.{s}"))
            mats.append(np.eye(3))
    return groups, np.array(dst), np.array(src), np.array(mats)


def to_model(vectors: np.ndarray) -> np.ndarray:
    return vectors @ AXES.T


def build(m, rng) -> tuple[BodyModel, dict]:
    names = list(m.bone_labels)
    parents = np.array([-1] + [int(p) for p in m.bone_parents[1:]])
    verts, heads, vb, hb, ratio, shape_data = shape_space(m, rng)
    log.info("shape PCA: %d components explain %.6f of the variance", N_SHAPE, ratio)
    skin_w = m.vertex_bone_weights.numpy().astype(np.float64)
    skin_i = m.vertex_bone_indices.numpy().astype(np.int64)
    keep = np.flatnonzero((skin_w > 0).any(axis=0))
    skin_w, skin_i = skin_w[:, keep], skin_i[:, keep]
    skin_i[skin_w == 0] = 0
    expr = m.blendshapes[-52:].numpy()  # (E, V, 3)
    expr_vertices = np.flatnonzero(np.abs(expr).sum(axis=(0, 2)) > 0)
    labels = list(m.facial_action_labels)
    kps, tips, palmar = pick_keypoints(verts, heads, names, skin_i, skin_w, expr, labels)
    frames = prior.segment_frames(
        to_model(heads), to_model(segment_tips(heads, parents, tips)), to_model(palmar)
    )
    limits = prior.anatomical_limits(tuple(names), frames)
    groups, c_dst, c_src, c_mat = groups_and_coupling(names, to_model(heads))
    blocks = {
        g: prior.gaussian_block(limits, np.array(groups[g])) for g in ("body", "L_hand", "R_hand")
    }
    model = BodyModel(
        name="default",
        source=f"generated from Anny {__import__('anny').__version__} (NAVER, Apache-2.0; "
        "MakeHuman assets CC0) by tools/build_body_model.py",
        joint_names=tuple(names),
        parents=parents,
        template=to_model(verts),
        faces=m.faces.numpy().astype(np.int64),
        uv=m.texture_coordinates.numpy().astype(np.float64),
        uv_faces=m.face_texture_coordinate_indices.numpy().astype(np.int64),
        shape_basis=np.einsum("ab,vbs->vas", AXES, vb),
        joints_template=to_model(heads),
        joints_shape_basis=np.einsum("ab,jbs->jas", AXES, hb),
        expr_names=tuple(labels),
        expr_vertices=expr_vertices,
        expr_basis=np.einsum("ab,evb->vae", AXES, expr[:, expr_vertices]),
        skin_index=skin_i,
        skin_weight=skin_w,
        keypoints=kps,
        joint_groups=groups,
        coupling_dst=c_dst,
        coupling_src=c_src,
        coupling_matrix=c_mat,
        prior=blocks,
        limit_frames=frames,
        limit_lower=limits.lower,
        limit_upper=limits.upper,
    )
    return model, {"shape_data": shape_data, "vb": vb, "hb": hb, "pca_ratio": ratio}


def fidelity(m, model: BodyModel, extra: dict, rng, n_cases: int) -> tuple[dict, dict]:
    """Residuals of our model against Anny's posed vertices, and reference cases to store."""
    C = template_orientations(m)
    n_j = model.n_joints
    t_phen = np.array([TEMPLATE[k] for k in PHENOTYPES])
    report: dict = {"pca_explained_variance": extra["pca_ratio"]}
    cases: dict[str, list] = {"theta": [], "t": [], "phi": [], "sigma": [], "vertices": []}
    sub = np.unique(
        np.concatenate(
            [rng.choice(model.n_vertices, 1500, replace=False), model.expr_vertices[::10]]
        )
    )

    def run(kind, phen, facial, free_only: bool, store: int, own_c: bool = False):
        n_b = len(phen)
        axis = rng.normal(size=(n_b, n_j, 3))
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        theta_eff = axis * rng.random((n_b, n_j, 1)) * 0.6
        if free_only:
            mask = np.zeros(n_j, bool)
            mask[
                list(
                    model.joint_groups["body"]
                    + model.joint_groups["L_hand"]
                    + model.joint_groups["R_hand"]
                )
            ] = True
            theta_eff[:, ~mask] = 0.0
        t = rng.normal(size=(n_b, 3)) * 0.2
        phi = project_shape(m, phen, extra["shape_data"], extra["vb"], extra["hb"])
        # Anny pins the root's head at its translation; ours adds t to the shape's root head.
        roots = [rest_joints(model, phi[b])[0] @ AXES for b in range(n_b)]
        # own_c: express the pose with this phenotype's rest orientations (what a fitter
        # would find), instead of the template's (the same parameters' meaning in Anny).
        poses = [
            theta_to_anny_pose(
                theta_eff[b],
                t[b],
                template_orientations(m, phen[b]) if own_c else C,
                model.parents,
                roots[b],
            )
            for b in range(n_b)
        ]
        ref, _ = anny_forward(
            m, np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses]), phen, facial
        )
        errs = []
        for b in range(n_b):
            # Coupled cases pose only the free joints in Anny, while our model spreads
            # the limbs' twist onto the twist bones: the residual is the coupling's effect.
            theta = theta_eff[b] if free_only else pose_from_effective(model, theta_eff[b])
            params = BodyParams(theta=theta, t=t[b], phi=phi[b], sigma=facial[b])
            ours = skin_mesh(model, params)
            err = np.linalg.norm(ours - to_model(ref[b]), axis=1)
            errs.append(err)
            if b < store:
                cases["theta"].append(theta)
                cases["t"].append(t[b])
                cases["phi"].append(phi[b])
                cases["sigma"].append(facial[b])
                cases["vertices"].append(to_model(ref[b])[sub])
        errs = np.concatenate(errs) * 1000.0
        report[kind] = {
            "max_mm": float(errs.max()),
            "mean_mm": float(errs.mean()),
            "p99_mm": float(np.percentile(errs, 99)),
            "cases": n_b,
        }
        log.info(
            "%-28s max %.4f mm, mean %.4f mm, p99 %.4f mm",
            kind,
            errs.max(),
            errs.mean(),
            np.percentile(errs, 99),
        )

    tmpl = np.tile(t_phen, (n_cases, 1))
    zero_face = np.zeros((n_cases, 52))
    run("template_random_pose", tmpl, zero_face, False, 3)
    facial = rng.random((n_cases, 52)) * (rng.random((n_cases, 52)) < 0.3)
    run("template_pose_expression", tmpl, facial, False, 2)
    phen = rng.random((n_cases, len(PHENOTYPES)))
    phen[:, 1] = 0.5 + 0.5 * phen[:, 1]
    run("random_phenotype_pose", phen, zero_face, False, 0)
    run("random_phenotype_pose_own_orient", phen, zero_face, False, 3, own_c=True)
    run("template_free_joints_coupled", tmpl, zero_face, True, 0)
    # The shape space alone: rest vertices of random phenotypes vs their PCA fit.
    phi = project_shape(m, phen, extra["shape_data"], extra["vb"], extra["hb"])
    _, out = anny_forward(
        m, np.tile(np.eye(3), (n_cases, n_j, 1, 1)), np.zeros((n_cases, 3)), phen, zero_face
    )
    rest_ref = out["rest_vertices"].numpy()
    err = (
        np.concatenate(
            [
                np.linalg.norm(rest_vertices(model, phi[b]) - to_model(rest_ref[b]), axis=1)
                for b in range(n_cases)
            ]
        )
        * 1000.0
    )
    report["random_phenotype_rest_shape_pca"] = {
        "max_mm": float(err.max()),
        "mean_mm": float(err.mean()),
    }
    log.info("%-28s max %.4f mm, mean %.4f mm", "rest shape (PCA only)", err.max(), err.mean())
    stored = {k: np.asarray(v) for k, v in cases.items()}
    stored["vertex_index"] = sub
    # 3 posed + 2 with expressions at the template, then 3 random phenotypes (own orientations)
    stored["n_template_cases"] = np.asarray(5)
    return report, stored


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "src/monocap/data/body_default.npz")
    ap.add_argument("--reference", type=Path, default=ROOT / "tests/body/data/anny_reference.npz")
    ap.add_argument("--report", type=Path, default=ROOT / "docs/body_model_fidelity.json")
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    rng = np.random.default_rng(args.seed)
    t0 = time.time()
    m = load_anny()
    model, extra = build(m, rng)
    save_body_model(model, args.out)
    log.info(
        "wrote %s (%.1f MB) in %.0f s", args.out, args.out.stat().st_size / 1e6, time.time() - t0
    )
    report, stored = fidelity(m, model, extra, rng, args.cases)
    args.reference.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.reference, **stored)
    args.report.parent.mkdir(parents=True, exist_ok=True)
    args.report.write_text(json.dumps(report, indent=2) + "\n")
    log.info("fidelity report: %s", json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
