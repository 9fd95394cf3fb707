"""Generate docs/accuracy.md (and the README's accuracy figures): monocap measured on
synthetic sequences, unseen CMU motions, four calibrated real views, real clips without
ground truth and a labelled photo.

Sections (``--only`` picks some; the others are taken from the last run's results):

- ``synthetic``: the procedural sequences of tools/acc_synthetic.py, exact ground truth;
- ``unseen``: CMU test-subject clips retargeted and rendered (tools/acc_unseen.py);
- ``pose2sim``: Pose2Sim's four calibrated views triangulated (tools/acc_pose2sim.py);
- ``real``: no-ground-truth figures on real clips (tools/acc_real.py);
- ``coco``: the hand-labelled photo with two people, COCO-WholeBody format (tools/acc_real.py).

Every sequence's result is cached under ``--work`` keyed by its inputs and monocap's code
(tools/acc_common.py), so a rerun only computes what changed. ``make accuracy`` runs it all
(about 20 minutes on 2 idle cores). ``--data`` is the shared data folder (default
``../shared/data`` beside the repository, or ``$MONOCAP_DATA``); sections whose data is
absent are left out of the document, saying so.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import acc_doc
from acc_common import REPO, Cache

SECTIONS = ("synthetic", "unseen", "pose2sim", "real", "coco")


def default_data() -> Path:
    env = os.environ.get("MONOCAP_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def run_section(name: str, data: Path, root: Path, cache: Cache, args) -> dict | None:
    """One section's results (None: its data is absent)."""
    if name == "synthetic":
        from acc_synthetic import PROCEDURAL, run_all

        seqs = [s for s in PROCEDURAL if not args.sequences or s.name in args.sequences]
        return run_all("synthetic", seqs, root, cache, not args.no_true_shape, {})
    if name == "unseen":
        from acc_synthetic import run_all
        from acc_unseen import sequences

        cmu = data / "cmu-mocap"
        if not cmu.is_dir():
            return None
        seqs, extra, segments = sequences(cmu, root, cache, args.sequences)
        return {
            "segments": segments,
            "sequences": {s.name: extra[s.name] for s in seqs},
            "results": run_all("unseen", seqs, root, cache, False, extra, given_height=True),
        }
    if name == "pose2sim":
        from acc_pose2sim import run

        return run(data / "pose2sim-single", root, cache)
    if name == "real":
        from acc_real import run_clips

        return {"clips": run_clips(data, root, cache)}
    if name == "coco":
        from acc_real import run_coco

        return run_coco(data, root, cache)
    raise ValueError(name)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--work",
        type=Path,
        default=Path("/tmp/monocap-accuracy"),
        help="where to keep the clips, work directories and the cache",
    )
    ap.add_argument("--data", type=Path, default=default_data(), help="the shared data folder")
    ap.add_argument("--only", nargs="*", choices=SECTIONS, help="sections to run (default all)")
    ap.add_argument("--sequences", nargs="*", help="only these sequences of the sections run")
    ap.add_argument("--no-cache", action="store_true", help="recompute everything")
    ap.add_argument(
        "--no-true-shape", action="store_true", help="skip the diagnostic fit with the true shape"
    )
    ap.add_argument("--doc", type=Path, default=REPO / "docs" / "accuracy.md")
    ap.add_argument("--readme", type=Path, default=REPO / "README.md")
    ap.add_argument(
        "--from-results", action="store_true", help="only rewrite the documents from --work"
    )
    ap.add_argument(
        "--also",
        type=Path,
        nargs="*",
        default=[],
        help="other --work folders (runs of other sections, e.g. in parallel) whose "
        "results.json sections are added where --work has none",
    )
    args = ap.parse_args(argv)
    args.work.mkdir(parents=True, exist_ok=True)
    saved_path = args.work / "results.json"
    saved = json.loads(saved_path.read_text()) if saved_path.is_file() else {"sections": {}}
    if not args.from_results:
        cache = Cache(args.work, enabled=not args.no_cache)
        for name in args.only or SECTIONS:
            t0 = time.perf_counter()
            result = run_section(name, args.data, args.work, cache, args)
            saved["sections"][name] = {
                "result": result,
                "seconds": time.perf_counter() - t0,
                "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                "python": platform.python_version(),
                "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            }
            saved_path.write_text(json.dumps(saved, indent=1))
    for other in args.also:
        more = json.loads((other / "results.json").read_text())["sections"]
        for name, entry in more.items():
            saved["sections"].setdefault(name, entry)
    acc_doc.contact_sheets(saved, [args.work, *args.also], args.doc.parent)
    lines = acc_doc.document(saved)
    args.doc.write_text("\n".join(lines) + "\n")
    acc_doc.update_readme(args.readme, acc_doc.readme_block(saved))
    print(f"wrote {args.doc} and the figures in {args.readme}", file=sys.stderr)


if __name__ == "__main__":
    main()
