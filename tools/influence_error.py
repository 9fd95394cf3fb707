"""Measure how far engines that read N skinning influences per vertex skin the default model.

Compares, against the model's full skinning (all influences), the N strongest influences
renormalised (what an engine does with a file that has more) and the N fitted by
:func:`monocap.export.influences.fit_influences` (what ``--max-influences N`` writes), on:

- the export tests' sequence (``tests/export/export_workdata.known_params``: every joint
  bent by 0.12 rad per axis, six frames), fitted on those frames and the generic poses, as
  ``monocap export`` does;
- held-out random poses of the joints the fit moves (seed ``CHECK_SEED``, not the fitted
  ones), at two amplitudes, with weights fitted on the generic poses only: what another
  motion retargeted onto the exported mesh gets.

- with ``--cmu DIR`` (the CMU data of /work/shared/data, README there), real motion: the
  first take of each CMU test subject (``monocap.mocap.split.TEST_SUBJECTS``), retargeted
  onto the model (``monocap.mocap.retarget``, about 30 frames per take), with weights fitted
  on the generic poses only and on the take's own frames plus them (as ``monocap export``
  fits them for a capture); nothing is chosen on these numbers.

``python tools/influence_error.py [--cmu DIR]`` prints the table; ``--write`` puts it into
docs/export.md between the ``influence-table`` markers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "export"))

from export_workdata import known_params  # noqa: E402

from monocap.body import BodyParams, load_body_model, skin_mesh  # noqa: E402
from monocap.export.influences import (  # noqa: E402
    CHECK_SEED,
    fit_influences,
    skin_with,
    training_poses,
    truncated_influences,
)

DOC = REPO / "docs" / "export.md"
BEGIN, END = "<!-- influence-table:begin -->", "<!-- influence-table:end -->"
FIT_GROUPS = ("torso", "head", "legs", "feet", "arms", "L_hand", "R_hand")


def errors_mm(model, params: list[BodyParams], inf) -> np.ndarray:
    """(P, V) distances in mm between ``inf``'s skinning and the full one."""
    return np.array(
        [
            1000 * np.linalg.norm(skin_with(model, p, inf) - skin_mesh(model, p), axis=1)
            for p in params
        ]
    )


def held_out(model, scale: float, n: int, phi: np.ndarray) -> list[BodyParams]:
    rng = np.random.default_rng(CHECK_SEED)
    free = np.zeros(model.n_joints, bool)
    for g in FIT_GROUPS:
        free[list(model.joint_groups[g])] = True
    out = []
    for _ in range(n):
        theta = np.where(free[:, None], rng.normal(scale=scale, size=(model.n_joints, 3)), 0.0)
        out.append(BodyParams(theta, np.zeros(3), phi, np.zeros(model.n_expr)))
    return out


def row(label: str, e: np.ndarray) -> str:
    worst = e.max(axis=0)  # per vertex, over the poses
    return (
        f"| {label} | {e.max():.1f} | {np.percentile(e, 99):.2f} | {int((worst > 3).sum())} "
        f"| {int((worst > 5).sum())} |"
    )


def cmu_rows(model, data_dir: Path, n: int, generic: np.ndarray, trunc) -> list[str]:
    from monocap.mocap.cmu import clip_names, load_clip, subject_file
    from monocap.mocap.retarget import retarget_clip
    from monocap.mocap.split import TEST_SUBJECTS

    errs: dict[str, list[np.ndarray]] = {"trunc": [], "generic": [], "own": []}
    for subject in TEST_SUBJECTS:
        clip = load_clip(data_dir, clip_names(subject_file(data_dir, subject))[0])
        rc = retarget_clip(model, clip, step=max(1, len(clip.positions) // 30))
        params = [BodyParams(th, np.zeros(3), rc.phi, np.zeros(model.n_expr)) for th in rc.theta]
        own = fit_influences(model, rc.phi, n, np.concatenate([rc.theta, generic]))
        errs["trunc"].append(errors_mm(model, params, trunc))
        errs["generic"].append(errors_mm(model, params, fit_influences(model, rc.phi, n, generic)))
        errs["own"].append(errors_mm(model, params, own))
    k = sum(len(e) for e in errs["trunc"])
    label = f"CMU test subjects' first takes ({len(TEST_SUBJECTS)} takes, {k} frames)"
    return [
        row(f"{label}, strongest renormalised", np.concatenate(errs["trunc"])),
        row(f"{label}, fitted on generic poses", np.concatenate(errs["generic"])),
        row(f"{label}, fitted on the take too (as exported)", np.concatenate(errs["own"])),
    ]


def table(n: int = 4, cmu: Path | None = None) -> str:
    model = load_body_model()
    seq = [known_params(model, i) for i in range(6)]
    phi = seq[0].phi
    generic = training_poses(model)
    trunc = truncated_influences(model, n)
    lines = [
        f"| {n} influences per vertex | max (mm) | 99th percentile (mm) | vertices > 3 mm "
        "| vertices > 5 mm |",
        "|---|---|---|---|---|",
    ]
    fitted = fit_influences(
        model, phi, n, np.concatenate([np.stack([p.theta for p in seq]), generic])
    )
    lines.append(row("test sequence, strongest renormalised", errors_mm(model, seq, trunc)))
    lines.append(row("test sequence, fitted (as exported)", errors_mm(model, seq, fitted)))
    generic_fit = fit_influences(model, phi, n, generic)
    for scale in (0.12, 0.3):
        poses = held_out(model, scale, 24, phi)
        lines.append(
            row(
                f"held-out poses {scale} rad, strongest renormalised",
                errors_mm(model, poses, trunc),
            )
        )
        lines.append(
            row(f"held-out poses {scale} rad, fitted", errors_mm(model, poses, generic_fit))
        )
    if cmu is not None:
        lines += cmu_rows(model, cmu, n, generic, trunc)
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="update docs/export.md")
    ap.add_argument("--cmu", type=Path, help="CMU data folder: add rows on real motion")
    args = ap.parse_args()
    text = table(cmu=args.cmu)
    print(text)
    if args.write:
        doc = DOC.read_text()
        head, rest = doc.split(BEGIN)
        _, tail = rest.split(END)
        DOC.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")


if __name__ == "__main__":
    main()
