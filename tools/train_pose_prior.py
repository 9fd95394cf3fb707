"""Learn the body pose prior (a Gaussian mixture, monocap.body.mixture) from retargeted CMU.

Usage::

    python tools/train_pose_prior.py --train build/cmu-retarget/train-s3 \
        --validation build/cmu-retarget/validation-s3 --out src/monocap/data/pose_prior.npz

Reads the clips ``tools/retarget_cmu.py`` wrote for the TRAINING subjects (a clip of another
split is refused), keeps their clean frames, adds each pose's left/right mirror image, and
fits mixtures of several sizes by EM (full covariances, k-means++ start, seeded). The size
kept is the one with the highest mean log-density on the VALIDATION subjects' clean frames;
every size's score is printed and stored in the file's provenance. Test subjects are never
read.
"""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np

from monocap.body import load_body_model
from monocap.body.mixture import PoseMixture, log_density, save_mixture
from monocap.mocap.retarget import load_retargeted
from monocap.mocap.split import Split, split_of

log = logging.getLogger("train_pose_prior")

# The body joints the fitter frees, without the root (its rotation is the view), the toes
# (CMU has none) and the clavicles (rigid in every CMU take: the data README's "static
# joints"; a prior learned from them would pin real shoulders). The anatomical prior keeps
# covering those.
PRIOR_JOINTS = (
    "spine04", "spine03", "spine02", "spine01", "neck01", "head",
    "upperleg01.L", "upperleg01.R", "lowerleg01.L", "lowerleg01.R", "foot.L", "foot.R",
    "upperarm01.L", "upperarm01.R",
    "lowerarm01.L", "lowerarm01.R", "wrist.L", "wrist.R",
)  # fmt: skip


def poses(folder: Path, split: Split, joints: list[int]) -> np.ndarray:
    """Clean frames' ``theta[joints]`` of every clip in ``folder``: ``(F, 3n)`` radians."""
    out = []
    for path in sorted(folder.glob("*.npz")):
        rc = load_retargeted(path)
        if split_of(rc.subject) is not split:
            raise SystemExit(f"{path}: subject {rc.subject} is not a {split.value} subject")
        out.append(rc.theta[rc.valid][:, joints].reshape(int(rc.valid.sum()), 3 * len(joints)))
    return np.concatenate(out)


def mirror(x: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """Left/right mirror images of poses ``(F, 3n)``: the model's x is the subject's left, so
    a mirror through x = 0 maps axis-angle (a, b, c) to (a, -b, -c) and swaps .L and .R."""
    swap = [
        names.index(n[:-1] + ("R" if n.endswith("L") else "L")) if n[-2:] in (".L", ".R") else i
        for i, n in enumerate(names)
    ]
    v = x.reshape(len(x), len(names), 3)[:, swap] * np.array([1.0, -1.0, -1.0])
    return v.reshape(len(x), -1)


def kmeans_pp(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    centres = [x[rng.integers(len(x))]]
    d2 = np.sum((x - centres[0]) ** 2, axis=1)
    for _ in range(1, k):
        centres.append(x[rng.choice(len(x), p=d2 / d2.sum())])
        d2 = np.minimum(d2, np.sum((x - centres[-1]) ** 2, axis=1))
    return np.asarray(centres)


def _mixture(names, weights, means, covs, prov="{}") -> PoseMixture:
    prec = np.linalg.inv(covs)
    chol = np.linalg.cholesky(0.5 * (prec + np.swapaxes(prec, 1, 2)))
    return PoseMixture(tuple(names), weights, means, chol, prov)


def fit_gmm(
    x: np.ndarray, k: int, names, rng: np.random.Generator, floor: float, iters: int = 60
) -> PoseMixture:
    """EM for a full-covariance mixture of ``k`` components on ``x (F, D)``; ``floor``
    radians^2 is added to every variance (chosen on validation: other subjects move in ways
    the training subjects did not)."""
    n, dim = x.shape
    means = kmeans_pp(x, k, rng)
    covs = np.tile(np.cov(x.T) + floor * np.eye(dim), (k, 1, 1))
    weights = np.full(k, 1.0 / k)
    prev = -np.inf
    n_iter = 0
    for n_iter in range(1, iters + 1):  # noqa: B007 (reported after the loop)
        mix = _mixture(names, weights, means, covs)
        d = x[:, None, :] - mix.means[None]
        r = np.einsum("kab,fka->fkb", mix.chol, d)
        logdet = np.sum(np.log(np.diagonal(mix.chol, axis1=1, axis2=2)), axis=1)
        comp = np.log(weights) + logdet - 0.5 * np.sum(r * r, axis=2)
        top = comp.max(axis=1, keepdims=True)
        resp = np.exp(comp - top)
        total = resp.sum(axis=1, keepdims=True)
        ll = float(np.mean(top[:, 0] + np.log(total[:, 0])))
        resp /= total
        nk = resp.sum(axis=0) + 1e-9
        weights = nk / n
        means = (resp.T @ x) / nk[:, None]
        for j in range(k):
            dj = x - means[j]
            covs[j] = (resp[:, j, None] * dj).T @ dj / nk[j] + floor * np.eye(dim)
        if ll - prev < 1e-4 * abs(ll):
            break
        prev = ll
    log.info("  k=%d: %d EM iterations, train mean log-density %.2f", k, n_iter, ll)
    return _mixture(names, weights, means, covs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", type=Path, required=True, help="retargeted training clips")
    ap.add_argument("--validation", type=Path, required=True, help="retargeted validation clips")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32])
    ap.add_argument("--max-frames", type=int, default=80000, help="training subsample")
    ap.add_argument("--floors-deg", type=float, nargs="+", default=[1.0, 2.0, 4.0, 8.0])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    model = load_body_model()
    joints = [model.joint(n) for n in PRIOR_JOINTS]
    train = poses(args.train, Split.TRAIN, joints)
    val = poses(args.validation, Split.VALIDATION, joints)
    train = np.concatenate([train, mirror(train, PRIOR_JOINTS)])
    rng = np.random.default_rng(args.seed)
    if len(train) > args.max_frames:
        train = train[rng.choice(len(train), args.max_frames, replace=False)]
    log.info("training poses %d (with mirrors), validation %d", len(train), len(val))
    scores, fits = {}, {}
    for k in args.sizes:
        for fl in args.floors_deg:
            rng_k = np.random.default_rng([args.seed, k])
            fits[k, fl] = fit_gmm(train, k, PRIOR_JOINTS, rng_k, np.radians(fl) ** 2)
            scores[k, fl] = float(np.mean(log_density(fits[k, fl], val)))
            log.info("  k=%d floor %g deg: validation mean log-density %.2f", k, fl, scores[k, fl])
    best = max(scores, key=scores.get)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    prov = {
        "source": "CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu), see NOTICE",
        "data": "training subjects of monocap.mocap.split, retargeted by tools/retarget_cmu.py",
        "tool": "tools/train_pose_prior.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "commit": commit,
        "training_poses": int(len(train)),
        "validation_poses": int(len(val)),
        "validation_log_density": {
            f"k={k} floor={f}deg": round(v, 3) for (k, f), v in scores.items()
        },
        "components": best[0],
        "variance_floor_deg": best[1],
        "seed": args.seed,
    }
    m = fits[best]
    save_mixture(args.out, PoseMixture(m.joint_names, m.weights, m.means, m.chol, json.dumps(prov)))
    log.info("kept k=%d, floor %g deg -> %s", *best, args.out)
    print(json.dumps(prov, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
