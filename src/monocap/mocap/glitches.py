"""The glitches the CMU files keep (data README, "Known problems"), found per frame.

Each test sets one bit of a per-frame ``flags (F,) uint8``; a frame is clean when no bit is
set. The thresholds are the README's own: a joint moving more than 0.5 m in one 1/24 s step,
a joint orientation turning more than 45 degrees in one step (mostly feet flipping), the
spine folded (hip to head under 0.40 m, normally 0.55-0.62 m) and the hip below the floor
(y < 0, where the floor is not reliable). A step glitch flags both frames of the step, since
the data cannot say which of the two is wrong. :mod:`monocap.mocap.retarget` adds
:data:`POOR_FIT` for frames the body model could not follow.
"""

from __future__ import annotations

import numpy as np

JUMP = 1  # a joint moved more than JUMP_M in one step
SPIN = 2  # a joint orientation turned more than SPIN_DEG in one step
FOLDED = 4  # hip to head shorter than FOLDED_M
BELOW_FLOOR = 8  # hip below y = 0
POOR_FIT = 16  # the retargeted model misses a joint by more than retarget.POOR_FIT_MM

FLAG_NAMES: dict[int, str] = {
    JUMP: "jump",
    SPIN: "spin",
    FOLDED: "folded",
    BELOW_FLOOR: "below_floor",
    POOR_FIT: "poor_fit",
}

JUMP_M = 0.5
SPIN_DEG = 45.0
FOLDED_M = 0.40
HIP, HEAD = 0, 4  # CMU joint indices (monocap.mocap.cmu.CMU_JOINTS)


def _step_flags(bad_step: np.ndarray, n: int) -> np.ndarray:
    """``(F-1,) bool`` per step -> ``(F,) bool``: both frames of every bad step."""
    out = np.zeros(n, dtype=bool)
    out[:-1] |= bad_step
    out[1:] |= bad_step
    return out


def glitch_flags(positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Per-frame glitch bits ``(F,) uint8`` of a clip: ``positions (F, 21, 3)`` metres (Y up),
    ``rotations (F, 21, 4)`` unit quaternions (w, x, y, z), both in the CMU world."""
    n = len(positions)
    flags = np.zeros(n, dtype=np.uint8)
    if n > 1:
        step = np.linalg.norm(np.diff(positions, axis=0), axis=-1).max(axis=1)
        flags[_step_flags(step > JUMP_M, n)] |= JUMP
        # Angle between consecutive unit quaternions: 2 acos |<q0, q1>|.
        dots = np.abs(np.sum(rotations[1:] * rotations[:-1], axis=-1)).clip(0.0, 1.0)
        turn = np.degrees(2.0 * np.arccos(dots)).max(axis=1)
        flags[_step_flags(turn > SPIN_DEG, n)] |= SPIN
    spine = np.linalg.norm(positions[:, HEAD] - positions[:, HIP], axis=-1)
    flags[spine < FOLDED_M] |= FOLDED
    flags[positions[:, HIP, 1] < 0.0] |= BELOW_FLOOR
    return flags


def describe(flags: np.ndarray) -> dict[str, int]:
    """How many frames carry each bit: ``{name: count}``."""
    return {name: int(np.count_nonzero(flags & bit)) for bit, name in FLAG_NAMES.items()}
