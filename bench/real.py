"""Real footage: `monocap detect` against MediaPipe Holistic, and every stage, as users run them.

The clip is a real 1080 x 1920, 60 fps video (Pose2Sim's single-person demo, camera 1, 100
frames; found under ``$MONOCAP_BENCH_DATA`` or the shared data folder next to the checkout,
never in the repository). Every number is a whole process, started the way a user starts
it, timed from outside with ``os.wait4`` (wall time, CPU time of all its threads, peak
RSS).

The peer is MediaPipe Holistic, the Python solution of the ``mediapipe==0.10.14`` wheel
(the networks our conversion comes from) with ``model_complexity=1``, run by
``bench/peer_holistic.py`` in its own virtual environment (``build/bench-mediapipe``, made
here with pip on first use, since the wheel brings its own OpenCV). Both read the same
file with OpenCV; the peer only keeps landmarks in memory, monocap writes its records.
Peer and monocap runs alternate, and the ratio is of the medians of the same run, so a
machine shared with other jobs slows both alike.

Then fit and refine run on that detect output (refine twice: as users start it, its
threads on every core, and pinned to one core, which the one-core budget means),
`monocap run --jobs 2` does the three stages in one command, and the same on the first
frames only shows that peak memory does not grow with the clip's length.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from monocap.io.sources import count_video_frames

ROOT = Path(__file__).resolve().parent.parent
CLIP = Path("pose2sim-single") / "cam01.mp4"
PEER_ENV = ROOT / "build" / "bench-mediapipe"
PEER_REQUIREMENT = "mediapipe==0.10.14"
REPS = 3  # alternating runs of each of monocap detect and the peer
# The targets of issue #17, stated next to what this run measured.
TARGET_DETECT_RATIO = 1.0  # detect / MediaPipe Holistic wall time, at most
TARGET_FIT_MS = 40.0  # fit, ms per real frame (whole process), at most
TARGET_REFINE_MS = 100.0  # refine, ms per 1080p frame on one core (CPU time), at most
TARGET_RUN_FPS = 5.0  # monocap run --jobs 2, frames/s on 2 cores, at least
SHORT = 50  # frames of the short run for the memory check
JOBS = 2  # monocap run --jobs


@dataclass(frozen=True)
class Proc:
    """One finished process: wall and CPU seconds, peak RSS in MB."""

    wall: float
    cpu: float
    rss_mb: float


def _one_core() -> None:
    """In the child before exec: run on the lowest core this process may use."""
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def run_process(cmd: list[str], env: dict[str, str] | None = None, one_core: bool = False) -> Proc:
    """Run ``cmd`` to the end; its own wall time, CPU time (user + sys) and max RSS.
    ``one_core``: pinned to one core (Linux), as a one-core budget means."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
        text=True,
        preexec_fn=_one_core if one_core else None,
    )
    # wait4 gives this child's own rusage (RUSAGE_CHILDREN would mix all children).
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read() if proc.stderr else ""
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:3])}... failed ({proc.returncode}): {err[-800:]}")
    return Proc(wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024)


def find_clip() -> Path | None:
    """The real clip, from ``$MONOCAP_BENCH_DATA`` or a shared ``data`` folder up the tree."""
    candidates = []
    if os.environ.get("MONOCAP_BENCH_DATA"):
        candidates.append(Path(os.environ["MONOCAP_BENCH_DATA"]))
    candidates += [p / "shared" / "data" for p in ROOT.parents]
    for folder in candidates:
        if (folder / CLIP).is_file():
            return folder / CLIP
    return None


def peer_python() -> Path:
    """The peer's interpreter, made with venv + pip on first use (RuntimeError if pip fails)."""
    python = PEER_ENV / "bin" / "python"
    probe = [str(python), "-c", "import mediapipe.python.solutions.holistic"]
    if python.exists() and subprocess.run(probe, capture_output=True).returncode == 0:
        return python
    print(f"   making {PEER_ENV} ({PEER_REQUIREMENT}, with pip)", flush=True)
    subprocess.run([sys.executable, "-m", "venv", "--clear", str(PEER_ENV)], check=True)
    pip = [str(python), "-m", "pip", "install", "--quiet", PEER_REQUIREMENT]
    done = subprocess.run(pip, capture_output=True, text=True)
    if done.returncode != 0 or subprocess.run(probe, capture_output=True).returncode != 0:
        raise RuntimeError(f"pip could not install {PEER_REQUIREMENT}: {done.stderr[-400:]}")
    return python


def monocap(*args: str) -> list[str]:
    return [sys.executable, "-m", "monocap.cli.app", *args, "--quiet"]


def _median(runs: list[Proc], what: str) -> float:
    return statistics.median(getattr(r, what) for r in runs)


def compare_detect(clip: Path, peer: Path, tmp: Path, frames: int) -> tuple[list[str], Proc]:
    runs: dict[str, list[Proc]] = {"peer": [], "detect": []}
    peer_cmd = [str(peer), str(ROOT / "bench" / "peer_holistic.py"), str(clip)]
    work = tmp / "detect-work"
    for rep in range(REPS):
        order = ("peer", "detect") if rep % 2 == 0 else ("detect", "peer")
        for name in order:
            if name == "peer":
                runs[name].append(run_process(peer_cmd))
            else:
                shutil.rmtree(work, ignore_errors=True)
                runs[name].append(run_process(monocap("detect", str(clip), "--out", str(work))))
    p, d = runs["peer"], runs["detect"]
    ratio = _median(d, "wall") / _median(p, "wall")
    cpu_ratio = _median(d, "cpu") / _median(p, "cpu")
    lines = [
        f"## Real footage: `monocap detect` vs MediaPipe Holistic ({frames} frames, 1080 x 1920)",
        "",
        f"{clip.parent.name}/{clip.name}, {frames} frames; whole processes (start-up, decoding "
        f"and, for monocap, writing the records included), {REPS} alternating runs each; "
        "medians. MediaPipe Holistic: the `mediapipe==0.10.14` wheel's Python solution, "
        "model_complexity 1, in its own environment.",
        "",
        "| process | wall s | frames/s | CPU s | CPU ms/frame | peak RSS MB |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label, rs in (("MediaPipe Holistic", p), ("monocap detect", d)):
        wall, cpu = _median(rs, "wall"), _median(rs, "cpu")
        lines.append(
            f"| {label} | {wall:.2f} | {frames / wall:.1f} | {cpu:.2f} | "
            f"{1000 * cpu / frames:.0f} | {max(r.rss_mb for r in rs):.0f} |"
        )
    lines += [
        "",
        f"**detect / MediaPipe Holistic wall time: {ratio:.2f}** (target: at most "
        f"{TARGET_DETECT_RATIO:.1f}; CPU time: {cpu_ratio:.2f}). "
        "Single runs, wall s: peer "
        + ", ".join(f"{r.wall:.1f}" for r in p)
        + "; detect "
        + ", ".join(f"{r.wall:.1f}" for r in d)
        + ".",
    ]
    return lines, d[-1]


def stages(clip: Path, tmp: Path, frames: int, detect: Proc | None) -> list[str]:
    """fit and refine on the compared detect run's output, then `monocap run` twice."""
    work = tmp / "detect-work"
    got: dict[str, Proc] = {}
    if detect is None or not (work / "detect").is_dir():
        got["detect"] = run_process(monocap("detect", str(clip), "--out", str(work)))
    else:
        got["detect (the last run above)"] = detect
    got["fit"] = run_process(monocap("fit", str(work)))
    got["refine"] = run_process(monocap("refine", str(work)))
    if hasattr(os, "sched_setaffinity"):
        # The budget is per core: the same run pinned to one (its threads share it).
        got["refine, pinned to one core"] = run_process(
            monocap("refine", str(work), "--force"), one_core=True
        )
    jobs = ["--jobs", str(JOBS)]
    whole = run_process(monocap("run", str(clip), "--out", str(tmp / "run"), *jobs))
    short = run_process(
        monocap("run", str(clip), "--out", str(tmp / "short"), "--end", str(SHORT), *jobs)
    )
    lines = [
        f"## Real footage: every stage ({frames} frames, 1080 x 1920)",
        "",
        "fit and refine each as its own process on the detect output above (refine once "
        "more pinned to one core), then "
        f"`monocap run --jobs {JOBS}` (all three stages in one command; refine windows in "
        f"{JOBS} worker processes while fit goes on); whole processes, start-up included. CPU "
        "and peak RSS include the workers (peak RSS: the largest process).",
        "",
        "| process | wall s | ms/frame (wall) | frames/s | CPU s | CPU ms/frame | peak RSS MB "
        "| target |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    run_label = f"run --jobs {JOBS} (detect + fit + refine)"
    targets = {
        "fit": f"≤ {TARGET_FIT_MS:.0f} ms/frame (wall)",
        "refine, pinned to one core": f"≤ {TARGET_REFINE_MS:.0f} ms/frame on one core (CPU)",
        run_label: f"≥ {TARGET_RUN_FPS:.0f} frames/s",
    }
    for label, r in [*got.items(), (run_label, whole)]:
        target = targets.get(label, "")
        lines.append(
            f"| {label} | {r.wall:.1f} | {1000 * r.wall / frames:.0f} | {frames / r.wall:.1f} "
            f"| {r.cpu:.1f} | {1000 * r.cpu / frames:.0f} | {r.rss_mb:.0f} | {target} |"
        )
    lines += [
        "",
        f"Peak memory of `monocap run --jobs {JOBS}`: {short.rss_mb:.0f} MB on the first "
        f"{SHORT} frames, {whole.rss_mb:.0f} MB on all {frames} "
        f"({whole.rss_mb / short.rss_mb:.2f}x for {frames / SHORT:.1f}x the frames; target: "
        "flat). "
        "Frames stream through detect and fit; each refine worker holds at most two "
        "windows (chunk + 2 x overlap frames), so memory is bounded by the window, not the "
        "clip.",
    ]
    return lines


def run() -> list[str]:
    clip = find_clip()
    if clip is None:
        return [
            "## Real footage",
            "",
            f"Not measured: {CLIP} not found (set MONOCAP_BENCH_DATA to the data folder).",
        ]
    frames = count_video_frames(clip)
    with tempfile.TemporaryDirectory() as tmp:
        try:
            peer = peer_python()
        except (RuntimeError, OSError, subprocess.CalledProcessError) as err:
            lines = ["## Real footage: detect vs MediaPipe Holistic", "", f"Not measured: {err}"]
            last = None
        else:
            lines, last = compare_detect(clip, peer, Path(tmp), frames)
        return lines + [""] + stages(clip, Path(tmp), frames, last)


if __name__ == "__main__":
    print("\n".join(run()))
