"""Fixtures of the fuzz suite: small good inputs, made once, that each case copies and breaks."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import toy_stage
from conftest import frame_image

from .fuzzlib import invoke

TOY = toy_stage.make_app()


@pytest.fixture(scope="session")
def toy_work_template(tmp_path_factory) -> Path:
    """A folder ``frames/`` of 8 PNGs and ``work/`` with the toy stage done on all of them."""
    root = tmp_path_factory.mktemp("toy")
    frames = root / "frames"
    frames.mkdir()
    for i in range(8):
        cv2.imwrite(str(frames / f"f{i:02d}.png"), frame_image(i))
    res = invoke("toy", frames, "--out", root / "work", "-q", command=TOY)
    assert res.exit_code == 0, res.output
    return root


@pytest.fixture
def toy_work(toy_work_template: Path, tmp_path: Path) -> Path:
    """A private copy of the toy work directory (its meta.json names the copy's frames)."""
    root = tmp_path / "toy"
    shutil.copytree(toy_work_template, root)
    meta = root / "work" / "meta.json"
    meta.write_text(meta.read_text().replace(str(toy_work_template), str(root)))
    res = invoke("toy", root / "frames", "--out", root / "work", "-q", command=TOY)
    assert res.exit_code == 0, res.output
    return root / "work"


@pytest.fixture(scope="session")
def fit_work_template(tmp_path_factory) -> Path:
    """A synthetic capture (frames, meta.json, detect and fit results) of 6 frames."""
    from synthetic_work import make_work

    root = tmp_path_factory.mktemp("fitwork")
    make_work(root, n=6, size=(240, 180), focal=240.0)
    return root


@pytest.fixture
def fit_work(fit_work_template: Path, tmp_path: Path) -> Path:
    root = tmp_path / "fitwork"
    shutil.copytree(fit_work_template, root)
    meta = root / "work" / "meta.json"
    meta.write_text(meta.read_text().replace(str(fit_work_template), str(root)))
    return root / "work"


@pytest.fixture(scope="session")
def noisy_png() -> bytes:
    img = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    return cv2.imencode(".png", img)[1].tobytes()


def _load(path: Path, name: str):
    """A helper module of another test folder, by path (the test folders are no packages)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


EVAL_HELPERS = _load(Path(__file__).resolve().parents[1] / "evaluate" / "conftest.py", "fuzz_eval")
GT_HELPERS = _load(
    Path(__file__).resolve().parents[1] / "evaluate" / "test_groundtruth.py", "fuzz_gt"
)


@pytest.fixture(scope="session")
def synth_sequence():
    from monocap.body import load_body_model
    from monocap.evaluate.synth import synthesize

    return synthesize(load_body_model(), EVAL_HELPERS.SMALL)


@pytest.fixture
def eval_work(tmp_path: Path, synth_sequence) -> tuple[Path, Path]:
    """(WORK with fit and detect results of the synthetic sequence, its synth folder)."""
    from monocap.evaluate.groundtruth import write_gt

    gt_dir = tmp_path / "synth"
    gt_dir.mkdir()
    write_gt(gt_dir, synth_sequence.gt)
    return EVAL_HELPERS.make_work(tmp_path / "work", synth_sequence.gt), gt_dir
