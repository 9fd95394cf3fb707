"""Draw the CMU subject split (run once; the result lives in src/monocap/mocap/split.py).

Per subject it counts clips of five kinds by simple statistics of the root and the joints:
walking (median horizontal root speed 0.8-1.9 m/s), running (over 2.3 m/s), jumping (both feet
over 25 cm up in 3 % of frames), low (hip under 0.6 m in 30 % of frames, yet mostly off the
floor) and reaching (a hand over 62 cm from the chest in 20 % of frames). Then, seeded, it
draws whole subjects (sessions recorded together stay together) until the test side holds
14-16 % of the frames with at least 4 clips of every kind, and the validation side 9-11 % with
at least 3. Usage: ``python tools/cmu_split.py ../shared/data/cmu-mocap``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

KINDS = ("walk", "run", "jump", "low", "reach")
SESSIONS = (("018", "019"), ("020", "021"), ("022", "023"), ("033", "034"))


def subject_stats(path: Path) -> dict[str, int]:
    """Frame count and clip counts per kind of one subject file."""
    d = np.load(path, allow_pickle=False)
    starts, root = d["clip_starts"], d["root"].astype(float)
    pos = d["positions"].astype(float)
    out = dict.fromkeys(KINDS, 0) | {"frames": int(starts[-1])}
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        if b - a < 24:
            continue
        r = root[a:b]
        speed = np.median(np.linalg.norm(np.diff(r[:, [0, 2]], axis=0), axis=1)) * 24
        feet = np.minimum(pos[a:b, 16, 1], pos[a:b, 20, 1]) + r[:, 1]
        chest = pos[a:b, 2]
        hand = np.maximum(
            np.linalg.norm(pos[a:b, 8] - chest, axis=1),
            np.linalg.norm(pos[a:b, 12] - chest, axis=1),
        )
        out["walk"] += int(0.8 < speed < 1.9)
        out["run"] += int(speed > 2.3)
        out["jump"] += int((feet > 0.25).mean() > 0.03 and speed < 4)
        out["low"] += int((r[:, 1] < 0.6).mean() > 0.3 and (r[:, 1] > 0.2).mean() > 0.5)
        out["reach"] += int((hand > 0.62).mean() > 0.2)
    return out


def draw(stats: dict[str, dict[str, int]], seed: int = 2026) -> tuple[list[str], list[str]]:
    """The test and validation subjects."""
    total = sum(v["frames"] for v in stats.values())
    units = list(SESSIONS) + [(s,) for s in sorted(stats) if not any(s in u for u in SESSIONS)]

    def share(sel):
        return sum(stats[s]["frames"] for u in sel for s in u) / total

    def covers(sel, n):
        return all(sum(stats[s][k] for u in sel for s in u) >= n for k in KINDS)

    def fill(order, target):
        chosen = []
        for u in order:
            if share(chosen) >= target:
                break
            chosen.append(u)
        return chosen

    rng = np.random.default_rng(seed)
    while True:
        order = [units[i] for i in rng.permutation(len(units))]
        test = fill(order, 0.14)
        if not (0.14 <= share(test) <= 0.16 and covers(test, 4)):
            continue
        val = fill([u for u in order if u not in test], 0.09)
        if 0.09 <= share(val) <= 0.11 and covers(val, 3):
            return sorted(s for u in test for s in u), sorted(s for u in val for s in u)


def main(data_dir: str) -> None:
    stats = {p.stem: subject_stats(p) for p in sorted(Path(data_dir).glob("*.npz"))}
    test, val = draw(stats)
    print("TEST_SUBJECTS =", tuple(test))
    print("VALIDATION_SUBJECTS =", tuple(val))


if __name__ == "__main__":
    main(sys.argv[1])
