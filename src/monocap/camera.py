"""Pinhole camera intrinsics: explicit, from a JSON file, or a documented default.

Pixel centres are at integer coordinates (OpenCV's convention), so the image centre is
((W - 1) / 2, (H - 1) / 2). The default, used when neither ``--focal`` nor ``--intrinsics`` is
given, puts the principal point there and sets ``fx = fy = sqrt(W^2 + H^2)`` (the image diagonal in
pixels; about 47 degrees of horizontal field of view for 16:9), a common guess for phone
and consumer cameras when nothing is known.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from monocap.errors import UsageError
from monocap.io.paths import existing


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels, and where they came from."""

    fx: float
    fy: float
    cx: float
    cy: float
    origin: str = "default"

    def matrix(self) -> np.ndarray:
        """The ``(3, 3) float64`` camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> Intrinsics:
        return Intrinsics(
            float(d["fx"]),
            float(d["fy"]),
            float(d["cx"]),
            float(d["cy"]),
            str(d.get("origin", "file")),
        )


# Focal lengths beyond this (pixels) are no camera: a 100 mm lens on a 1 um pixel is 1e5.
MAX_FOCAL_PX = 1e7


def check_intrinsics(intr: Intrinsics, where: str) -> Intrinsics:
    """``intr`` when its values are a camera (finite, 0 < f <= MAX_FOCAL_PX); else UsageError."""
    values = (intr.fx, intr.fy, intr.cx, intr.cy)
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"{where}: camera values must be finite numbers, not {values}")
    if not (0 < intr.fx <= MAX_FOCAL_PX and 0 < intr.fy <= MAX_FOCAL_PX):
        raise UsageError(
            f"{where}: fx and fy must be positive and at most {MAX_FOCAL_PX:g} pixels, "
            f"not {intr.fx:g}, {intr.fy:g}"
        )
    if max(abs(intr.cx), abs(intr.cy)) > MAX_FOCAL_PX:
        raise UsageError(f"{where}: principal point ({intr.cx:g}, {intr.cy:g}) is out of range")
    return intr


def default_intrinsics(width: int, height: int) -> Intrinsics:
    """The documented default for a ``width`` x ``height`` image (see module docstring)."""
    f = math.hypot(width, height)
    return Intrinsics(f, f, (width - 1) / 2.0, (height - 1) / 2.0, "default: fx=fy=image diagonal")


def focal_intrinsics(focal: float, width: int, height: int) -> Intrinsics:
    """Intrinsics from ``--focal PIXELS`` with the principal point at the image centre."""
    if not (math.isfinite(focal) and 0 < focal <= MAX_FOCAL_PX):
        raise UsageError(
            f"--focal must be a positive number of pixels (at most {MAX_FOCAL_PX:g}), not {focal}"
        )
    return Intrinsics(focal, focal, (width - 1) / 2.0, (height - 1) / 2.0, "--focal")


def load_intrinsics(path: Path) -> Intrinsics:
    """Read ``{"fx":..,"fy":..,"cx":..,"cy":..}`` (or ``{"K": [[..],[..],[..]]}``) from JSON."""
    path = existing(path, "intrinsics file")
    try:
        d = json.loads(Path(path).read_text())
        if not isinstance(d, dict):
            raise TypeError("the file holds no JSON object")
        if "K" in d:
            k = np.asarray(d["K"], dtype=float).reshape(3, 3)
            d = {"fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2]}
        for key in ("fx", "fy", "cx", "cy"):
            if isinstance(d.get(key), bool) or not isinstance(d.get(key), int | float):
                raise TypeError(f"{key} must be a number, not {d.get(key)!r}")
        intr = Intrinsics.from_dict({**d, "origin": f"--intrinsics {Path(path).name}"})
    except (OSError, ValueError, KeyError, TypeError, OverflowError) as err:
        raise UsageError(
            f"cannot read intrinsics from {path}: expected JSON with fx, fy, cx, cy ({err})"
        ) from err
    return check_intrinsics(intr, f"intrinsics in {path}")
