"""A learned pose prior: a Gaussian mixture over the body joints' rotations (as SMPLify's).

The mixture is learned from real motion capture (``tools/train_pose_prior.py``: the CMU
training subjects retargeted onto the default body model, mirrored left/right) and shipped in
``src/monocap/data/pose_prior.npz`` with its provenance. Over ``x = theta[joints].ravel()``
(D = 3n, radians) component k has weight ``w_k``, mean ``mu_k`` and precision
``L_k L_k^T`` (``L_k`` lower triangular). As in SMPLify, the prior is the best single
component: ``E(x) = min_k ||L_k^T (x - mu_k)||^2 + c_k`` with ``c_k = -2 log w_k -
2 log det L_k`` (twice the component's negative log-density up to a constant), offset so
the best component of all costs 0. As residuals: ``r = [L_k^T (x - mu_k), sqrt(c_k - c_min)]``
for the chosen k; the Jacobian is ``[L_k^T; 0]`` (exact between component switches, where E
itself stays continuous).
"""

from __future__ import annotations

import functools
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monocap.body.model import BodyModel
from monocap.errors import BadModelFile
from monocap.io.npz import write_npz

MIXTURE_KIND = "monocap-pose-mixture"
MIXTURE_VERSION = 1


@dataclass(frozen=True)
class PoseMixture:
    """``joint_names (n,)``, ``weights (K,)``, ``means (K, D)`` radians, ``chol (K, D, D)``
    lower Cholesky factors of the precisions, ``provenance`` (a JSON text)."""

    joint_names: tuple[str, ...]
    weights: np.ndarray
    means: np.ndarray
    chol: np.ndarray
    provenance: str = "{}"

    @property
    def n_components(self) -> int:
        return len(self.weights)

    @functools.cached_property
    def constants(self) -> np.ndarray:
        """``c_k - min c`` (K,), the components' fixed costs (module docstring)."""
        logdet = np.sum(np.log(np.abs(np.diagonal(self.chol, axis1=1, axis2=2))), axis=1)
        c = -2.0 * np.log(self.weights) - 2.0 * logdet
        return c - c.min()

    def joints(self, model: BodyModel) -> np.ndarray:
        """The mixture's joints as indices of ``model`` ``(n,) int64``."""
        return np.asarray([model.joint(n) for n in self.joint_names], dtype=np.int64)


def mixture_residuals(mix: PoseMixture, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Residuals ``(D + 1,)``, their Jacobian ``(D + 1, D)`` wrt ``x (D,)`` and the chosen
    component (module docstring)."""
    r, k = mixture_values(mix, x)
    return r, mixture_jacobian(mix, k), k


def mixture_values(mix: PoseMixture, x: np.ndarray) -> tuple[np.ndarray, int]:
    """:func:`mixture_residuals` without the Jacobian: residuals ``(D + 1,)`` and the chosen
    component, whose Jacobian (constant) :func:`mixture_jacobian` gives."""
    x = np.asarray(x, dtype=np.float64)
    d = x[None, :] - mix.means  # (K, D)
    r_all = np.einsum("kab,ka->kb", mix.chol, d)  # L_k^T d_k
    energy = np.sum(r_all * r_all, axis=1) + mix.constants
    k = int(np.argmin(energy))
    return np.concatenate([r_all[k], [np.sqrt(mix.constants[k])]]), k


def mixture_jacobian(mix: PoseMixture, k: int) -> np.ndarray:
    """d residuals / d x ``(D + 1, D)`` of component ``k`` (:func:`mixture_residuals`)."""
    return np.concatenate([mix.chol[k].T, np.zeros((1, mix.means.shape[1]))])


def log_density(mix: PoseMixture, x: np.ndarray) -> np.ndarray:
    """Mixture log-density ``(F,)`` of poses ``x (F, D)`` (all components, not the min)."""
    d = x[:, None, :] - mix.means[None]  # (F, K, D)
    r = np.einsum("kab,fka->fkb", mix.chol, d)
    logdet = np.sum(np.log(np.abs(np.diagonal(mix.chol, axis1=1, axis2=2))), axis=1)
    dim = x.shape[1]
    comp = (
        np.log(mix.weights) + logdet - 0.5 * np.sum(r * r, axis=2) - 0.5 * dim * np.log(2 * np.pi)
    )
    top = comp.max(axis=1, keepdims=True)
    return (top + np.log(np.exp(comp - top).sum(axis=1, keepdims=True)))[:, 0]


def save_mixture(path: Path, mix: PoseMixture) -> None:
    """Write ``mix`` as a small float32 ``.npz`` (the format of ``pose_prior.npz``)."""
    write_npz(
        Path(path),
        {
            "kind": np.asarray(MIXTURE_KIND),
            "schema_version": np.int64(MIXTURE_VERSION),
            "joint_names": np.asarray(mix.joint_names),
            "weights": np.asarray(mix.weights, np.float64),
            "means": np.asarray(mix.means, np.float32),
            "chol": np.asarray(mix.chol, np.float32),
            "provenance": np.asarray(mix.provenance),
        },
    )


def read_mixture(path: Path) -> PoseMixture:
    """Read a mixture file (raises :class:`BadModelFile` with one line on any problem)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as d:
            if str(d["kind"]) != MIXTURE_KIND or int(d["schema_version"]) != MIXTURE_VERSION:
                raise ValueError("not a pose mixture of schema 1")
            names = tuple(str(n) for n in d["joint_names"])
            weights = np.asarray(d["weights"], np.float64)
            means = np.asarray(d["means"], np.float64)
            chol = np.asarray(d["chol"], np.float64)
            prov = str(d["provenance"])
            json.loads(prov)
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as err:
        raise BadModelFile(f"{path}: not a usable pose mixture ({err})") from err
    k, dim = means.shape if means.ndim == 2 else (0, 0)
    if (
        dim != 3 * len(names)
        or weights.shape != (k,)
        or chol.shape != (k, dim, dim)
        or not np.all(weights > 0)
    ):
        raise BadModelFile(f"{path}: pose mixture arrays have inconsistent shapes")
    return PoseMixture(names, weights / weights.sum(), means, np.tril(chol), prov)


def default_mixture_path() -> Path:
    return Path(__file__).resolve().parent.parent / "data" / "pose_prior.npz"


@functools.lru_cache(maxsize=4)
def load_mixture(path: str | None = None) -> PoseMixture:
    """The shipped mixture (``src/monocap/data/pose_prior.npz``), or the one at ``path``."""
    return read_mixture(Path(path) if path else default_mixture_path())
