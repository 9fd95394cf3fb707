"""Refine speed, memory and effect on a synthetic 1080p sequence (one core).

The sequence is :func:`tests.synthetic_work.make_work` at 1920 x 1080 (the person about
840 px tall): the default body model in a smooth motion under a random texture, and fits
jittered by about 2 degrees per body joint and 1 cm. The stage runs in a child process with
one thread for numpy's BLAS, OpenCV and onnxruntime, so the number is what one core gives;
times are the process's CPU time (``time.process_time``), which a busy machine inflates less
than the wall clock, reported beside it.
Reported: milliseconds per frame of the whole stage (driver, file I/O and all) and of its
parts, peak memory at two sequence lengths that both hold full windows (flat in the length:
one window is held at a time), and the body keypoints' acceleration error, MPJPE and
PA-MPJPE of the fit, of the fit through the 6 Hz Butterworth baseline
(:mod:`monocap.refine.baseline`) and of refine.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import child_json

N_FRAMES = 48
SIZE = (1920, 1080)
# Memory at two lengths that both hold full windows (chunk 32 + 2 x 8 context), at 640x360:
# the views are 256 px crops whatever the resolution, so the size only saves render time.
MEMORY_RUNS = ((96, (640, 360)), (192, (640, 360)))
PF = ("theta", "t", "phi", "sigma")


def _make(root: Path, n_frames: int, size: tuple[int, int]) -> dict:
    """Write the sequence (frames, detect, fit) and its truth; a process of its own, so the
    stage's process measures the stage's memory alone."""
    from tests.synthetic_work import make_work

    focal = 1500.0 * size[0] / 1920
    _, truths, fits, _ = make_work(root, n=n_frames, size=size, focal=focal, ext="jpg")
    for name, ps in (("truth", truths), ("fits", fits)):
        np.savez(root / f"{name}.npz", **{k: np.stack([getattr(p, k) for p in ps]) for k in PF})
    return {}


def _stage(root: Path, n_frames: int, size: tuple[int, int]) -> dict:
    import cv2

    cv2.setNumThreads(1)
    from monocap.body import BodyParams, load_body_model
    from monocap.evaluate import metrics
    from monocap.fit.model import KeypointModel
    from monocap.io.sources import open_source
    from monocap.io.workdir import WorkDir
    from monocap.refine import stage, window
    from monocap.refine.baseline import butterworth
    from monocap.refine.stage import RefineStage
    from monocap.stage import StageContext, run_stage

    km = KeypointModel(load_body_model())
    work = WorkDir(root / "work")
    meta = work.read_meta()
    ctx = StageContext(work, meta, open_source(meta.source["path"], fps=25.0))
    st = RefineStage(km, "default", selected=meta.selected())
    st._build()  # the per-model tables and the network, outside the timing
    parts: dict[str, list[float]] = {k: [] for k in ("read+view", "view", "flow", "solve")}
    timed = {
        "read+view": (stage.RefineStage, "_make_views"),
        "view": (stage, "make_view"),
        "flow": (stage, "pair_flow"),
        "solve": (window.WindowSolver, "solve"),
    }
    for key, (owner, name) in timed.items():
        original = getattr(owner, name)

        def wrapped(*a, _f=original, _k=key, **kw):
            t0 = time.process_time()
            out = _f(*a, **kw)
            parts[_k].append(time.process_time() - t0)
            return out

        setattr(owner, name, wrapped)
    chunk_rss: list[float] = []  # resident memory after each chunk (Linux /proc), MB
    solve_chunk = st._solve_chunk

    def sampled(*a, **kw):
        out = solve_chunk(*a, **kw)
        with open("/proc/self/statm") as fh:
            chunk_rss.append(int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20)
        return out

    st._solve_chunk = sampled
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0, c0 = time.perf_counter(), time.process_time()
    run_stage(st, ctx, meta.selected(), force=True, progress=False)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    # The stage's peak, read before the scoring below: that reads every frame's parameters
    # and grew the process's peak with the sequence's length (353 -> 519 MB at 96 -> 192
    # frames, when this was read at the end), though the stage itself stays flat.
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rows = km.slices["body"]

    def load(name: str) -> list[BodyParams]:
        with np.load(root / f"{name}.npz", allow_pickle=False) as d:
            arrays = {k: d[k] for k in PF}  # each field decompressed once, not per frame
        return [BodyParams(*(arrays[k][f] for k in PF)) for f in range(n_frames)]

    refined = [
        BodyParams(*(np.asarray(work.read_frame("refine", f)[k], float) for k in PF))
        for f in range(n_frames)
    ]
    gt, fit, ref = (
        np.stack([km.keypoints(p)[rows] for p in ps])
        for ps in (load("truth"), load("fits"), refined)
    )
    pts = {"fit": fit, "butterworth": butterworth(fit, 25.0), "refine": ref}
    return {
        "ms_per_frame": 1000 * cpu / n_frames,
        "wall_ms_per_frame": 1000 * total / n_frames,
        "ms_parts": {k: 1000 * sum(v) / n_frames for k, v in parts.items()},
        "peak_rss_mb": peak_mb,
        "rss_before_mb": rss0 / 1024,
        "chunk_rss_mb": chunk_rss,
        "accel": {k: metrics.accel_error(p, gt) for k, p in pts.items()},
        "mpjpe": {k: metrics.mpjpe(p, gt, None) for k, p in pts.items()},
        "pa_mpjpe": {k: metrics.pa_mpjpe(p, gt) for k, p in pts.items()},
    }


def _run_child(n_frames: int, size: tuple[int, int] = SIZE) -> dict:
    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("make", "stage"):
            out = child_json("refine", mode, tmp, str(n_frames), "x".join(map(str, size)), env=env)
    return out


def run() -> list[str]:
    r = _run_child(N_FRAMES)
    mem = [_run_child(n, size) for n, size in MEMORY_RUNS]
    s = r["ms_parts"]
    stages = ("fit", "butterworth", "refine")

    def row(label: str, key: str) -> str:
        return f"| {label} | " + " | ".join(f"{r[key][k]:.1f}" for k in stages) + " |"

    return [
        "## refine (sequence windows with texture consistency)",
        "",
        f"{N_FRAMES} frames at {SIZE[0]}x{SIZE[1]}, one core (child process, 1 thread).",
        "",
        "| measure | value |",
        "|---|---:|",
        f"| whole stage, CPU ms per frame | {r['ms_per_frame']:.0f} |",
        f"| whole stage, wall-clock ms per frame | {r['wall_ms_per_frame']:.0f} |",
        f"| reading (decoding) the frames, ms | {s['read+view'] - s['view']:.1f} |",
        f"| views (skin, crop, rasterise, segment), ms | {s['view']:.1f} |",
        f"| synthetic image + Farneback flow (forward + backward), ms | {s['flow']:.1f} |",
        f"| window solve (sparse LM), ms | {s['solve']:.1f} |",
        f"| peak memory of the stage's process, {MEMORY_RUNS[0][0]} -> {MEMORY_RUNS[1][0]} "
        f"frames at 640x360 (MB) | {mem[0]['peak_rss_mb']:.0f} -> {mem[1]['peak_rss_mb']:.0f} |",
        f"| resident memory after each chunk, {MEMORY_RUNS[1][0]} frames (MB) | "
        + ", ".join(f"{v:.0f}" for v in mem[1]["chunk_rss_mb"])
        + " |",
        "",
        "| body keypoints | fit | fit + Butterworth 6 Hz | refine |",
        "|---|---:|---:|---:|",
        row("acceleration error (mm/frame^2)", "accel"),
        row("MPJPE (mm)", "mpjpe"),
        row("PA-MPJPE (mm)", "pa_mpjpe"),
    ]


if __name__ == "__main__":
    mode = {"make": _make, "stage": _stage}[sys.argv[1]]
    w, h = (int(v) for v in sys.argv[4].split("x"))
    print(json.dumps(mode(Path(sys.argv[2]), int(sys.argv[3]), (w, h))))
