"""Retargeted clips in memory (:class:`RetargetedClip`) and on disk (one ``.npz`` per clip).

The file's fields are listed in docs/format.md ("Retargeted motion clips"); reading checks
its kind, schema version, dtypes and shapes, and raises :class:`BadGroundTruth` with one line
saying what is wrong.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monocap.errors import BadGroundTruth
from monocap.io.npz import read_npz, write_npz
from monocap.mocap.cmu import CMU_JOINTS

CLIP_KIND = "monocap-retargeted-clip"
CLIP_VERSION = 1


@dataclass(frozen=True)
class RetargetedClip:
    """A CMU clip on the body model.

    ``theta (F, J, 3)`` axis-angle radians of the model's joints (row 0 the root's world
    rotation), ``trans (F, 3)`` metres: the body's ``t`` (the root's head is at
    ``rest_joints(phi)[0] + trans``), in the CMU world turned into model axes (x = CMU X,
    y = down, z = -CMU Z; the floor near y = 0); ``phi (S,)`` the subject's shape; ``fps`` of
    the stored frames; ``frames (F,)`` their indices in the CMU clip; ``joint_error_mm
    (F, 21)`` distance of each CMU joint (``CMU_JOINTS``) from its model match, NaN where it
    has none; ``flags (F,) uint8`` glitch bits (:mod:`monocap.mocap.glitches`), 0 when clean.
    """

    name: str
    subject: str
    model: str
    theta: np.ndarray
    trans: np.ndarray
    phi: np.ndarray
    fps: float
    frames: np.ndarray
    joint_error_mm: np.ndarray
    flags: np.ndarray

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    @property
    def valid(self) -> np.ndarray:
        """``(F,) bool``: frames without any glitch bit."""
        return self.flags == 0

    def mean_joint_error_mm(self) -> np.ndarray:
        """``(21,)`` mean error per CMU joint over the clean frames (NaN without a match)."""
        err = self.joint_error_mm[self.valid]
        out = np.full(len(CMU_JOINTS), np.nan)
        matched = ~np.all(np.isnan(self.joint_error_mm), axis=0)
        if len(err):
            out[matched] = err[:, matched].mean(axis=0)
        return out


def save_retargeted(path: Path, rc: RetargetedClip) -> None:
    """Write ``rc`` to ``path`` (.npz, atomic, byte-reproducible)."""
    write_npz(
        Path(path),
        {
            "kind": np.asarray(CLIP_KIND),
            "schema_version": np.int64(CLIP_VERSION),
            "name": np.asarray(rc.name),
            "subject": np.asarray(rc.subject),
            "model": np.asarray(rc.model),
            "theta": np.asarray(rc.theta, np.float32),
            "trans": np.asarray(rc.trans, np.float32),
            "phi": np.asarray(rc.phi, np.float32),
            "fps": np.float64(rc.fps),
            "frames": np.asarray(rc.frames, np.int64),
            "joint_error_mm": np.asarray(rc.joint_error_mm, np.float32),
            "cmu_joints": np.asarray(CMU_JOINTS),
            "flags": np.asarray(rc.flags, np.uint8),
        },
    )


def _need(data: dict[str, np.ndarray], key: str, where: Path) -> np.ndarray:
    if key not in data:
        raise BadGroundTruth(f"{where}: not a retargeted clip (no field {key!r})")
    return data[key]


def load_retargeted(path: Path) -> RetargetedClip:
    """Read a clip written by :func:`save_retargeted` (float64 arrays in memory)."""
    path = Path(path)
    try:
        data = read_npz(path)
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise BadGroundTruth(f"cannot read the retargeted clip {path}: {err}") from err
    if str(_need(data, "kind", path)) != CLIP_KIND:
        raise BadGroundTruth(f"{path}: not a retargeted clip (kind {str(data['kind'])!r})")
    version = int(_need(data, "schema_version", path))
    if version != CLIP_VERSION:
        raise BadGroundTruth(f"{path}: retargeted clip schema {version}, expected {CLIP_VERSION}")
    theta = np.asarray(_need(data, "theta", path), np.float64)
    trans = np.asarray(_need(data, "trans", path), np.float64)
    frames = np.asarray(_need(data, "frames", path), np.int64)
    err = np.asarray(_need(data, "joint_error_mm", path), np.float64)
    flags = np.asarray(_need(data, "flags", path))
    phi = np.asarray(_need(data, "phi", path), np.float64)
    n = len(frames)
    ok = (
        theta.ndim == 3
        and theta.shape[0] == n
        and theta.shape[2] == 3
        and trans.shape == (n, 3)
        and err.shape == (n, len(CMU_JOINTS))
        and flags.shape == (n,)
        and flags.dtype == np.uint8
        and phi.ndim == 1
        and n > 0
    )
    if not ok:
        raise BadGroundTruth(f"{path}: retargeted clip arrays have inconsistent shapes")
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(trans)) and np.all(np.isfinite(phi))):
        raise BadGroundTruth(f"{path}: retargeted clip holds non-finite values")
    fps = float(_need(data, "fps", path))
    if not fps > 0:
        raise BadGroundTruth(f"{path}: retargeted clip fps must be positive, not {fps}")
    return RetargetedClip(
        name=str(_need(data, "name", path)),
        subject=str(_need(data, "subject", path)),
        model=str(_need(data, "model", path)),
        theta=theta,
        trans=trans,
        phi=phi,
        fps=fps,
        frames=frames,
        joint_error_mm=err,
        flags=flags,
    )
