"""How far the lifter's training poses are from the scored ground truth's conventions.

For each retarget segment of a folder prepared by ``tools/val_sequences.py prepare``
(``FOLDER/motions/<subject>_<take>_<start>.npz``, the full-rate LM retarget that
``monocap synth --motion`` renders and scores; VALIDATION subjects), poses the same frames of
the CMU take the two ways ``tools/lifter_data.py`` can (``retarget``: the LM at key frames,
``transfer``: session 1's quick orientation transfer), all with the segment's own shape, and
reports against the segment's poses: the mean distance of the 24 lifter keypoints relative
to the mid-hip point (mm), and the mean angle (degrees) of neck -> nose and of
mid-hip -> neck.

Usage: ``python tools/lifter_conventions.py CMU_DIR /work/wt/valset [--key-step 8]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import lifter_data as ld

from monocap.body import BodyModel, load_body_model, point_set
from monocap.mocap.cmu import load_clip
from monocap.mocap.retarget import load_retargeted


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Mean degrees between the rows of ``a`` and ``b`` ``(F, 3)``."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return float(np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0))).mean())


def compare(model: BodyModel, posed: np.ndarray, truth: np.ndarray, names: list[str]) -> dict:
    """Keypoint distance and head / torso angles of ``posed`` against ``truth`` ``(F, K, 3)``."""
    hips = [names.index("R_hip"), names.index("L_hip")]
    nose, neck = names.index("nose"), names.index("neck")
    p = posed - posed[:, hips].mean(axis=1, keepdims=True)
    t = truth - truth[:, hips].mean(axis=1, keepdims=True)
    return {
        "keypoints_mm": round(1000.0 * float(np.linalg.norm(p - t, axis=-1).mean()), 1),
        "neck_nose_deg": round(_angle_deg(p[:, nose] - p[:, neck], t[:, nose] - t[:, neck]), 1),
        "hips_neck_deg": round(_angle_deg(p[:, neck], t[:, neck]), 1),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("data", type=Path, help="the CMU folder (NNN.npz per subject)")
    ap.add_argument("folder", type=Path, help="prepared by tools/val_sequences.py prepare")
    ap.add_argument("--key-step", type=int, default=8)
    args = ap.parse_args(argv)
    segments = sorted((args.folder / "motions").glob("*_*_*.npz"))
    if not segments:
        print(f"lifter_conventions: no segments in {args.folder / 'motions'}", file=sys.stderr)
        return 2
    model = load_body_model()
    pts = point_set(model, ld.GROUPS)
    names = list(pts.names)
    result = {}
    for path in segments:
        rc = load_retargeted(path)
        subject, take, start = path.stem.split("_")
        clip = load_clip(args.data, f"{subject}_{take}")
        frames = int(start) + rc.frames
        truth = ld.pose_points(model, pts, rc.theta, rc.phi)
        theta, _, _ = ld.retarget_take(model, clip, rc.phi, args.key_step)
        with np.load(args.data / f"{int(subject):03d}.npz", allow_pickle=False) as d:
            quick = ld.Retargeter(model, d["rest_positions"]).theta(
                clip.rotations, d["rest_rotations"].astype(np.float64)
            )
        result[path.stem] = {
            "retarget": compare(
                model, ld.pose_points(model, pts, theta[frames], rc.phi), truth, names
            ),
            "transfer": compare(
                model, ld.pose_points(model, pts, quick[frames], rc.phi), truth, names
            ),
        }
    print(f"| segment | retarget, key step {args.key_step}: mm / neck->nose / hips->neck (deg) "
          "| transfer: mm / neck->nose / hips->neck |")  # fmt: skip
    print("|---|---|---|")
    for name, r in result.items():
        cells = [
            f"{r[s]['keypoints_mm']} / {r[s]['neck_nose_deg']} / {r[s]['hips_neck_deg']}"
            for s in ("retarget", "transfer")
        ]
        print(f"| {name} | {cells[0]} | {cells[1]} |")
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
