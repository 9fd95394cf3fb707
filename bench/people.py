"""Speed of `monocap detect` with one and two people (`--max-people`, docs/multi.md).

Two 720p videos of skimage's astronaut panning slowly: one with her alone, one with two
copies of her side by side. Each runs in a fresh process through the shared driver: the
one-person video with the default tracker (`max_people` 1) and with the several-people
tracker (`max_people` 0), the two-person video with the several-people tracker, each
`REPEATS` times in alternating rounds (the fastest run is kept: the machine may be
shared). The issue asks that detect's time grow at most linearly with the number of
people: the table gives wall and CPU time (every thread of the process) per frame and per
person tracked, and the closing line the CPU time of two people over one, both with the
several-people tracker in this run (at most 2 is linear). Needs the default networks.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from bench import child_json

SIZE = (1280, 720)
FRAMES = 30
SIDE = 560  # each person's picture, pixels
REPEATS = 2


def make_video(path: Path, people: int, frames: int) -> None:
    import skimage.data

    person = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
    person = cv2.resize(person, (SIDE, SIDE), interpolation=cv2.INTER_AREA)
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, SIZE)
    for i in range(frames):
        canvas = np.full((SIZE[1], SIZE[0], 3), 96, np.uint8)
        shift = int(60 * i / max(frames - 1, 1))
        for k in range(people):
            x = 20 + shift + k * (SIDE + 60)
            canvas[100 : 100 + SIDE, x : x + SIDE] = person
        out.write(canvas)
    out.release()


def run_once(video: Path, work: Path, max_people: int) -> dict:
    """Detect every frame of ``video``; wall time and the people found per frame."""
    from monocap.detect.networks import DefaultNetworks
    from monocap.detect.people import persons
    from monocap.detect.stage import DetectStage
    from monocap.pipeline.context import context_for_source
    from monocap.stage import run_stage

    stage = DetectStage(DefaultNetworks.open(), max_people=max_people)
    ctx = context_for_source(str(video), work)
    t, cpu = time.perf_counter(), time.process_time()
    report = run_stage(stage, ctx, ctx.meta.selected(), progress=False)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    found = [len(persons(ctx.work.read_frame("detect", i))) for i in ctx.meta.selected()]
    return {"frames": report.computed, "wall": wall, "cpu": cpu, "people": float(np.mean(found))}


def _child(people: int, max_people: int) -> dict:
    return child_json("people", str(people), str(max_people))


def run() -> list[str]:
    from monocap.errors import ModelsMissing
    from monocap.nets.store import open_model

    try:
        open_model("pose_landmark_full")
    except ModelsMissing as err:
        return ["## detect with several people", "", f"Not measured: {err}"]
    lines = [
        f"## detect with several people ({FRAMES} frames of 720p, `--max-people`)",
        "",
        "| video | --max-people | people found per frame | wall ms per frame | CPU ms per "
        "frame | CPU ms per frame and person |",
        "|---|---|---|---|---|---|",
    ]
    configs = ((1, 1), (1, 0), (2, 0))
    # Alternating rounds, so that a change in the machine's load hits every video alike.
    runs = {c: [] for c in configs}
    for _ in range(REPEATS):
        for c in configs:
            runs[c].append(_child(*c))
    cpu = {}
    for people, max_people in configs:
        r = min(runs[(people, max_people)], key=lambda x: x["cpu"])
        n = max(r["frames"], 1)
        ms, cpu_ms = 1000 * r["wall"] / n, 1000 * r["cpu"] / n
        cpu[(people, max_people)] = cpu_ms
        per = cpu_ms / max(r["people"], 1e-9)
        lines.append(
            f"| {people} person(s) | {max_people} | {r['people']:.2f} | {ms:.0f} | "
            f"{cpu_ms:.0f} | {per:.0f} |"
        )
    ratio = cpu[(2, 0)] / cpu[(1, 0)]
    lines += [
        "",
        f"CPU time of two people over one (`--max-people 0`, this run): {ratio:.2f} "
        f"({'at most linear' if ratio <= 2.0 else 'more than linear'}).",
    ]
    return lines


def main(argv: list[str]) -> int:
    people, max_people = int(argv[0]), int(argv[1])
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "people.mp4"
        make_video(video, people, FRAMES)
        result = run_once(video, Path(tmp) / "work", max_people)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
