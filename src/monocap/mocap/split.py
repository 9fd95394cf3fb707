"""The one subject split of the CMU motion capture data, fixed before anything was trained.

Drawn once by ``tools/cmu_split.py`` (seed 2026) over whole subjects: the test subjects hold
15.8 % of the 502,690 frames, the validation subjects 10.5 %, and both contain walking,
running, jumping, low (sitting, crouching, lying) and reaching clips. Subjects recorded
together in one session (18-19, 20-21, 22-23, 33-34) were kept on one side. No training, tuning
or weight choice may read a test subject; every quoted accuracy number is on them.
"""

from __future__ import annotations

import enum

TEST_SUBJECTS: tuple[str, ...] = (
    "001", "010", "017", "111", "117", "121", "124", "127", "137", "143",
)  # fmt: skip
VALIDATION_SUBJECTS: tuple[str, ...] = (
    "005", "029", "035", "037", "040", "113", "115", "138",
)  # fmt: skip


class Split(enum.Enum):
    """Which side of the split a subject is on."""

    TRAIN = "train"
    VALIDATION = "validation"
    TEST = "test"


def split_of(subject: str) -> Split:
    """The split of a CMU subject number (``"7"``, ``"07"`` and ``"007"`` are one subject)."""
    key = f"{int(subject):03d}"
    if key in TEST_SUBJECTS:
        return Split.TEST
    if key in VALIDATION_SUBJECTS:
        return Split.VALIDATION
    return Split.TRAIN


def subjects_in(split: Split, available: list[str] | tuple[str, ...]) -> list[str]:
    """The subjects of ``available`` (three-digit strings) that lie in ``split``, sorted."""
    return sorted(s for s in available if split_of(s) is split)
