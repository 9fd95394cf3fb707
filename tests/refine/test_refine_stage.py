"""refine on a synthetic sequence with known motion: less jitter, no worse accuracy."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from monocap import pipeline
from monocap.body import BodyParams
from monocap.cli.app import app
from monocap.evaluate import metrics
from synthetic_work import make_work

runner = CliRunner()


def body_points(km, records) -> np.ndarray:
    rows = km.slices["body"]
    return np.stack([km.keypoints(p)[rows] for p in records])


def load_params(work, stage: str, n: int) -> list[BodyParams]:
    out = []
    for f in range(n):
        r = work.read_frame(stage, f)
        out.append(BodyParams(*(np.asarray(r[k], float) for k in ("theta", "t", "phi", "sigma"))))
    return out


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return make_work(tmp_path_factory.mktemp("refine"), n=10)


def test_refine_reduces_acceleration_error_and_keeps_mpjpe(seq):
    work, truths, fits, km = seq
    done = pipeline.refine(work.root)
    assert done.computed == len(truths) and not done.failed
    refined = load_params(work, "refine", len(truths))
    gt, fit, ref = body_points(km, truths), body_points(km, fits), body_points(km, refined)
    acc_fit, acc_ref = metrics.accel_error(fit, gt), metrics.accel_error(ref, gt)
    mp_fit, mp_ref = metrics.mpjpe(fit, gt, None), metrics.mpjpe(ref, gt, None)
    assert acc_ref <= 0.6 * acc_fit, (acc_fit, acc_ref)
    assert mp_ref <= mp_fit + 1.0, (mp_fit, mp_ref)
    statuses = [str(work.read_frame("refine", f)["refine_status"]) for f in range(10)]
    assert statuses.count("tracked") >= 8, statuses
    rec = work.read_frame("refine", 5)
    assert int(rec["n_tracked"]) > 100 and rec["theta"].shape == fits[0].theta.shape
    assert set(work.read_frame("fit", 5)) <= set(rec)  # fit's layout, plus refine's fields


def test_a_cut_falls_back_to_the_fit_and_restarts(tmp_path):
    work, truths, fits, km = make_work(tmp_path, n=5, seed=1, cut_at=3)
    assert not pipeline.refine(work.root).failed
    rec = work.read_frame("refine", 3)
    assert str(rec["refine_status"]) == "fallback"
    np.testing.assert_allclose(rec["theta"], fits[3].theta, atol=1e-6)
    assert str(work.read_frame("refine", 4)["refine_status"]) in ("tracked", "fallback")


def test_chunks_as_separate_jobs_match_one_run(seq, tmp_path):
    work, truths, _, _ = seq
    import shutil

    one = tmp_path / "one"
    shutil.copytree(work.root, one, ignore=shutil.ignore_patterns("refine"))
    split = tmp_path / "split"
    shutil.copytree(work.root, split, ignore=shutil.ignore_patterns("refine"))
    args = ["--chunk", "4", "--overlap", "2", "--quiet", "--vertices", "600"]

    def refine(work, *extra):
        return subprocess.Popen(
            [sys.executable, "-m", "monocap.cli.app", "refine", str(work), *args, *extra]
        )

    # Both sides in fresh processes: run inside this long-lived test process, the reference
    # once differed from the shards in the last bits (which LM then carries along).
    assert refine(one).wait(timeout=300) == 0
    procs = [refine(split, "--shard", f"{k}/3") for k in (1, 2, 3)]
    assert [p.wait(timeout=300) for p in procs] == [0, 0, 0]
    for f in range(len(truths)):
        a = (one / "refine" / f"{f:06d}.npz").read_bytes()
        b = (split / "refine" / f"{f:06d}.npz").read_bytes()
        assert a == b, f"frame {f} differs"
    from monocap.io.workdir import WorkDir

    w = WorkDir(one)
    # Chunks of 4 solved with 2 frames of context on each side.
    windows = [tuple(w.read_frame("refine", f)["refine_window"]) for f in (0, 4, 8)]
    assert windows == [(0, 5), (2, 9), (6, 9)]


def test_refine_needs_fit(tmp_path, image_dir):
    from monocap.camera import default_intrinsics
    from monocap.io.sources import open_source
    from monocap.io.workdir import WorkDir

    w = WorkDir(tmp_path / "w")
    src = open_source(image_dir)
    w.init(src.info, default_intrinsics(64, 48), {"start": 0, "end": None, "step": 1})
    res = runner.invoke(app, ["refine", str(w.root)])
    assert res.exit_code == 11 and "monocap fit" in res.output
    res = runner.invoke(app, ["refine", str(w.root), "--chunk", "3", "--overlap", "3"])
    assert res.exit_code == 2


def test_killed_refine_resumes_to_identical_files(seq, tmp_path, kill_when_written):
    import shutil

    work = seq[0]
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    for d in (clean, killed):
        shutil.copytree(work.root, d, ignore=shutil.ignore_patterns("refine"))
    cmd = [sys.executable, "-m", "monocap.cli.app", "refine", "--quiet", "--vertices", "600"]
    assert subprocess.run([*cmd, str(clean)], timeout=300).returncode == 0
    proc = subprocess.Popen([*cmd, str(killed)])
    assert 4 <= kill_when_written(proc, killed / "refine", "*.npz", 4) < 10
    assert subprocess.run([*cmd, str(killed)], timeout=300).returncode == 0
    for f in range(10):
        name = f"{f:06d}.npz"
        assert (killed / "refine" / name).read_bytes() == (clean / "refine" / name).read_bytes()


def test_spread_vertices_are_far_apart_and_remembered_as_copies():
    from monocap.refine.stage import spread_vertices

    rng = np.random.default_rng(3)
    v = rng.normal(size=(500, 3))
    first = spread_vertices(v, 40)
    assert len(set(first.tolist())) == 40 and np.all(np.diff(first) > 0)
    # Farthest-point sampling: every chosen vertex is at least as far from the others as
    # the typical nearest-neighbour gap of the cloud.
    d = np.linalg.norm(v[first][:, None] - v[first][None], axis=-1) + np.eye(40) * 1e9
    assert d.min() > 0.3
    first[:] = 0  # the caller's own array: the remembered answer is untouched
    again = spread_vertices(v.copy(), 40)
    np.testing.assert_array_equal(again, spread_vertices(v, 40))
    assert len(set(again.tolist())) == 40


def test_refine_compares_the_points_fit_compared(tmp_path):
    """Fit's records say which points its 2D terms compared (``keypoint_defs``); refine's
    window compares the same: the detector's own points after a default fit, the model's
    for records without the field; records of both kinds fail with a clear message."""
    from monocap.pipeline.refine import RefineSession

    work, truths, fits, km = make_work(tmp_path, n=4, seed=2)
    assert RefineSession(work.root).stage.kmodel.detector_digest is None  # no field: model
    for f in range(4):
        rec = work.read_frame("fit", f)
        work.write_frame("fit", f, {**rec, "keypoint_defs": np.asarray("detector")})
    session = RefineSession(work.root)
    assert session.stage.kmodel.detector_digest is not None
    done = pipeline.refine(work.root, session=session)
    assert done.computed == 4 and not done.failed
    assert str(work.read_frame("refine", 2)["keypoint_defs"]) == "detector"
    assert "detector_keypoints_digest" in session.stage.settings()

    rec = work.read_frame("fit", 2)
    work.write_frame("fit", 2, {**rec, "keypoint_defs": np.asarray("model")})
    done = pipeline.refine(work.root, force=True)
    assert done.failed
    assert any("run fit again with one --keypoints" in why for why in done.failed.values())
