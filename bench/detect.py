"""Speed and memory of `monocap detect` on a 720p video (body + both hands + face).

The video is skimage's astronaut scaled onto a 1280 x 720 canvas, panning slowly, written
with OpenCV; the whole stage runs on it through the shared driver (decoding, networks,
maps, compressed records), looking for both hands on every frame. The networks' own time
is measured in the same run by timing every ``infer`` call. Peak memory (max RSS) is
measured in a fresh process per video length, to show it does not grow with the video.
Needs the default networks (`monocap models fetch`).
"""

from __future__ import annotations

import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from bench import child_json

SIZE = (1280, 720)
SHORT, LONG = 40, 160


def make_video(path: Path, frames: int) -> None:
    import skimage.data

    person = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
    person = cv2.resize(person, (640, 640), interpolation=cv2.INTER_AREA)[:600]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, SIZE)
    for i in range(frames):
        canvas = np.full((SIZE[1], SIZE[0], 3), 96, np.uint8)
        x = 200 + int(300 * i / max(frames - 1, 1))
        canvas[60:660, x : x + 640] = person
        out.write(canvas)
    out.release()


class Timed:
    """A Model wrapper that records when each ``infer`` call ran (calls may overlap, since
    the hands and face run side by side)."""

    def __init__(self, model) -> None:
        self.model, self.spans = model, []

    def infer(self, inputs):
        t = time.perf_counter()
        out = self.model.infer(inputs)
        self.spans.append((t, time.perf_counter()))
        return out

    @property
    def seconds(self) -> float:
        return sum(b - a for a, b in self.spans)


def busy_seconds(spans: list[tuple[float, float]]) -> float:
    """Wall-clock time covered by at least one of the (start, end) spans."""
    total, end = 0.0, -float("inf")
    for a, b in sorted(spans):
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def run_once(video: Path, work: Path) -> dict:
    """Detect every frame of ``video`` into ``work``; timings and peak memory of this process."""
    from monocap.detect.networks import DefaultNetworks
    from monocap.detect.stage import DetectStage
    from monocap.detect.tracker import DetectSettings
    from monocap.pipeline.context import context_for_source
    from monocap.stage import run_stage

    nets = DefaultNetworks.open()
    timed = {role: Timed(getattr(nets, role)) for role in nets.__dataclass_fields__}
    # Look for both hands on every frame, however unsure the pose is of the wrists, so the
    # hand networks always run: the full body + both hands + face workload.
    stage = DetectStage(DefaultNetworks(**timed), DetectSettings(min_wrist_visibility=0.0))
    ctx = context_for_source(str(video), work)
    t = time.perf_counter()
    report = run_stage(stage, ctx, ctx.meta.selected(), progress=False)
    wall = time.perf_counter() - t
    return {
        "frames": report.computed,
        "failed": len(report.failed),
        "wall": wall,
        "nets": busy_seconds([span for m in timed.values() for span in m.spans]),
        "per_net": {r: [m.seconds, len(m.spans)] for r, m in timed.items()},
        "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _child(frames: int) -> dict:
    return child_json("detect", str(frames))


def run() -> list[str]:
    from monocap.errors import ModelsMissing
    from monocap.nets.store import open_model

    try:
        open_model("pose_landmark_full")
    except ModelsMissing as err:
        return ["## detect", "", f"Not measured: {err}"]
    short, long = _child(SHORT), _child(LONG)
    fps = long["frames"] / long["wall"]
    net_fps = long["frames"] / long["nets"]
    lines = [
        "## detect (720p video, body + both hands + face)",
        "",
        "| measure | value |",
        "|---|---|",
        f"| frames | {long['frames']} ({long['failed']} failed) |",
        f"| whole stage incl. decoding and writing, frames/s | {fps:.1f} |",
        f"| networks alone (same run: time any network was running), frames/s | {net_fps:.1f} |",
        f"| whole stage / networks time | {long['wall'] / long['nets']:.2f} |",
        f"| peak RSS, {SHORT} frames | {short['maxrss_mb']:.0f} MB |",
        f"| peak RSS, {LONG} frames | {long['maxrss_mb']:.0f} MB |",
    ]
    for role, (sec, calls) in long["per_net"].items():
        per = 1000 * sec / max(calls, 1)
        lines.append(f"| {role}: calls, ms per call | {calls}, {per:.1f} |")
    return lines


def main(argv: list[str]) -> int:
    frames = int(argv[0])
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "walk.mp4"
        make_video(video, frames)
        result = run_once(video, Path(tmp) / "work")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
