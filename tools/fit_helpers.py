"""Fit the default model's helper joints and write the table monocap ships.

``monocap.export.helpers.fit_helpers`` on the generic random poses
(``monocap.export.influences.training_poses``, no captured data) at the mean shape, with
the module's ``TARGET_M`` / ``MAX_HELPERS``; the result goes to
``src/monocap/data/helpers_default.npz`` with the model's key, which ``monocap export``
checks before using it (a test fails when the table is stale: rerun this tool).

``python tools/fit_helpers.py [--out PATH]`` (about a minute on two idle cores).
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import numpy as np

from monocap.body import load_body_model
from monocap.export.helpers import TABLE_NAME, fit_helpers, layered, save_table
from monocap.export.influences import training_poses

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "src" / "monocap" / "data" / TABLE_NAME)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    model = load_body_model()
    start = time.perf_counter()
    fit = fit_helpers(model, np.zeros(model.n_shape), training_poses(model))
    save_table(args.out, model, fit)
    layers = layered(fit, model.skin_index, model.skin_weight)
    logging.info(
        "%d helpers in %.0f s -> %s (%.0f kB); %d joint copies, %d JOINTS sets, "
        "set 0's share alpha: min %.3f, median %.3f over the vertices with helpers",
        len(fit.coeff),
        time.perf_counter() - start,
        args.out,
        args.out.stat().st_size / 1000,
        len(layers.copies),
        layers.index.shape[1] // 4,
        layers.alpha[layers.alpha < 1].min(),
        np.median(layers.alpha[layers.alpha < 1]),
    )


if __name__ == "__main__":
    main()
