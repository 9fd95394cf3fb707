"""docs/accuracy.md and the README's accuracy figures, from tools/accuracy.py's results."""

from __future__ import annotations

from pathlib import Path

from acc_common import fmt, mean

GROUPS = ("body", "hands", "feet", "face")
BEGIN, END = "<!-- accuracy:begin (tools/accuracy.py) -->", "<!-- accuracy:end -->"
STAGE_TITLES = {
    "fit": "before refine (fit)",
    "refine": "after refine",
    "fit+butterworth": "fit through the Butterworth baseline (6 Hz, zero phase)",
    "fit-true-shape": "fit given the true shape (diagnostic)",
    "fit-true-height": "fit given the subject's true height (`--height`)",
}


def _section(saved: dict, name: str):
    entry = saved["sections"].get(name)
    return None if entry is None else entry["result"]


def _mean_body(results: dict, stage: str, key: str) -> float | None:
    return mean([r[stage]["groups"]["body"][key] for r in results.values() if stage in r])


def summary(saved: dict) -> list[str]:
    """The headline figures (also the README's block)."""
    out = []
    for name, label in (("synthetic", "procedural synthetic"), ("unseen", "unseen CMU-motion")):
        res = _section(saved, name)
        if name == "unseen" and res:
            res = res["results"]
        if not res:
            continue
        cells = []
        for stage in ("fit", "refine", "fit+butterworth"):
            mp, pa = _mean_body(res, stage, "mpjpe_mm"), _mean_body(res, stage, "pa_mpjpe_mm")
            acc = _mean_body(res, stage, "accel_error_mm")
            cells.append(f"{stage} {fmt(mp)} / {fmt(pa)} mm (accel {fmt(acc, 2)})")
        given = _mean_body(res, "fit-true-height", "root_error_mm")
        if given is not None:
            mp = _mean_body(res, "fit-true-height", "mpjpe_mm")
            pa = _mean_body(res, "fit-true-height", "pa_mpjpe_mm")
            cells.append(f"fit given the true height (`--height`) {fmt(mp)} / {fmt(pa)} mm")
        out.append(
            f"- Body MPJPE / PA-MPJPE on {len(res)} {label} sequences: " + "; ".join(cells) + "."
        )
        roots = [
            f"{label_} {fmt(_mean_body(res, stage, 'root_error_mm'), 0)}"
            for stage, label_ in (("fit", "fit"), ("fit-true-height", "given the true height"))
            if _mean_body(res, stage, "root_error_mm") is not None
        ]
        if given is not None:
            out.append(f"- Root position error on the {label} sequences (mm): {'; '.join(roots)}.")
    p2s = _section(saved, "pose2sim")
    if p2s:
        views = p2s["scores"].values()
        cells = []
        for stage in ("fit", "refine", "fit+butterworth"):
            mp = mean([v[stage]["mpjpe_mm"] for v in views])
            pa = mean([v[stage]["pa_mpjpe_mm"] for v in views])
            cells.append(f"{stage} {fmt(mp)} / {fmt(pa)} mm")
        out.append(
            "- Real video against multi-view pseudo ground truth (Pose2Sim, 4 views, "
            f"triangulation reprojection median {fmt(p2s['reprojection_px']['median'])} px): "
            "body MPJPE / PA-MPJPE per single view, mean of 4: " + "; ".join(cells) + "."
        )
    real = _section(saved, "real")
    if real and real.get("clips"):
        cells = []
        for clip, stages in real["clips"].items():
            px = [
                f"{s} {fmt(stages[s]['reprojection_px']['body']['median'])}"
                for s in ("fit", "refine")
                if s in stages
            ]
            cells.append(f"{clip}: " + ", ".join(px))
        out.append(
            "- Real clips without ground truth, median body 2D distance to the detections "
            "of the points fit compared with them (px): " + "; ".join(cells) + "."
        )
    return out


def error_table(results: dict, stage: str) -> list[str]:
    """MPJPE / PA-MPJPE per group, accel, root and heights of one stage."""
    lines = [
        "MPJPE / PA-MPJPE in mm; accel: acceleration error, mm/frame²; root: distance of the "
        "fitted mid-hip from the true one (no alignment), mm; height: true / fitted rest "
        "height of the shape, m.",
        "",
        "| sequence | frames fitted | body | hands | feet | face | body accel | root | height |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        if stage not in r:
            continue
        e = r[stage]
        cells = [
            f"{fmt(e['groups'][g]['mpjpe_mm'])} / {fmt(e['groups'][g]['pa_mpjpe_mm'])}"
            for g in GROUPS
        ]
        hm = r.get("height_m", {})
        fitted = hm.get("true" if stage in ("fit-true-shape", "fit-true-height") else "fitted")
        lines.append(
            f"| {name} | {e['stage_frames']}/{e['frames']} | "
            + " | ".join(cells)
            + f" | {fmt(e['groups']['body']['accel_error_mm'], 2)} | "
            f"{fmt(e['groups']['body']['root_error_mm'], 0)} | "
            f"{fmt(hm.get('true'), 2)} / {fmt(fitted, 2)} |"
        )
    rows = [r[stage] for r in results.values() if stage in r]
    cells = [
        f"{fmt(mean([e['groups'][g]['mpjpe_mm'] for e in rows]))} / "
        f"{fmt(mean([e['groups'][g]['pa_mpjpe_mm'] for e in rows]))}"
        for g in GROUPS
    ]
    acc = mean([e["groups"]["body"]["accel_error_mm"] for e in rows])
    root = mean([e["groups"]["body"]["root_error_mm"] for e in rows])
    lines.append("| **mean** | | " + " | ".join(cells) + f" | {fmt(acc, 2)} | {fmt(root, 0)} | |")
    return lines


def detection_table(results: dict) -> list[str]:
    lines = [
        "2D px: the fitted model's projection against the true keypoints (detect's own 2D "
        "error in brackets); PCK of detect's keypoints; detected: in-image keypoints found "
        "with confidence >= 0.2 (in brackets: of those not hidden by the body).",
        "",
        "| sequence | person found | body 2D px | hands 2D px | face 2D px | body PCK | "
        "hands detected | face detected | feet detected |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        g = r["fit"]["groups"]
        px = [
            f"{fmt(g[k]['error_2d_px'])} ({fmt(g[k]['detect_error_px'])})"
            for k in ("body", "hands", "face")
        ]
        det = [
            f"{fmt(g[k]['detected'], percent=True)} ({fmt(g[k]['detected_visible'], percent=True)})"
            for k in ("hands", "face", "feet")
        ]
        lines.append(
            f"| {name} | {fmt(r['fit']['person_detected'], percent=True)} | "
            + " | ".join(px)
            + f" | {fmt(g['body']['detect_pck'], percent=True)} | "
            + " | ".join(det)
            + " |"
        )
    return lines


def timing_table(results: dict) -> list[str]:
    lines = ["| sequence | synth | detect | fit | refine |", "|---|---|---|---|---|"]
    for name, r in results.items():
        s, n = r["seconds"], r["fit"]["frames"]
        cells = [
            fmt(s.get(k, 0) / n, 2) if k in s else "-" for k in ("synth", "detect", "fit", "refine")
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def synthetic_section(results: dict, title: str, intro: list[str], stages: tuple) -> list[str]:
    lines = [f"## {title}", "", *intro, ""]
    for stage in stages:
        if any(stage in r for r in results.values()):
            lines += [f"### 3D error, {STAGE_TITLES[stage]}", "", *error_table(results, stage), ""]
    lines += ["### 2D and detection (fit)", "", *detection_table(results), ""]
    lines += ["### Time per frame (seconds; the machine was shared)", "", *timing_table(results)]
    return lines


def _ran(saved: dict, name: str) -> str:
    e = saved["sections"][name]
    return (
        f"{e['when']}, {e['seconds'] / 60:.1f} min (cached sequences take no time), "
        f"Python {e['python']}, {e['machine']}"
    )


def document(saved: dict) -> list[str]:
    """docs/accuracy.md as lines."""
    lines = [
        "# Accuracy",
        "",
        "Generated by `make accuracy` (`python tools/accuracy.py`; do not edit by hand). "
        "Metrics are defined in [eval.md](eval.md): MPJPE after root alignment (mid-hip for "
        "body and feet, the wrist for each hand, the centroid for the face), PA-MPJPE after "
        "a per-frame similarity alignment, acceleration error, 2D errors in pixels. Every "
        "table beside refine gives fit's keypoints through a zero-phase 6 Hz Butterworth "
        "filter (`monocap.refine.baseline`), the baseline a temporal refinement must beat.",
        "",
        "## Summary",
        "",
        *summary(saved),
        "",
    ]
    synth = _section(saved, "synthetic")
    if synth:
        lines += synthetic_section(
            synth,
            "Procedural synthetic sequences",
            [
                f"Run {_ran(saved, 'synthetic')}. The project's own motions "
                "(tools/acc_synthetic.py) rendered by `monocap synth` at 640x360, 30 fps, "
                "captured with the known camera "
                "(`--intrinsics`) and scored by `monocap eval --in-image-only` (the upper-body "
                "framings show no legs). The fitted model is the one that made the images, "
                "and the motions are the ones the pipeline was developed on.",
                "",
                "![the middle frame of each sequence](accuracy_frames.jpg)",
            ],
            ("fit", "refine", "fit+butterworth", "fit-true-shape"),
        )
        lines.append("")
    unseen = _section(saved, "unseen")
    if unseen:
        seg = ", ".join(
            f"{k}: {c} from frame {s}" for k, (c, s) in sorted(unseen["segments"].items())
        )
        lines += synthetic_section(
            unseen["results"],
            "Unseen motions: CMU test subjects",
            [
                f"Run {_ran(saved, 'unseen')}. Motions nobody tuned on: 1.5 s windows of CMU "
                "clips of the test subjects (`monocap.mocap.split.TEST_SUBJECTS`), chosen by "
                "motion statistics (tools/acc_unseen.py), retargeted onto the body model "
                "(`monocap.mocap.retarget`) and rendered by `monocap synth --motion` at 24 fps "
                "(the CMU rate). Travelling motions: `--travel pan` in side and three-quarter "
                f"views, `remove` in the back view. Windows: {seg}.",
                "",
                "![the middle frame of each sequence](accuracy_unseen_frames.jpg)",
            ],
            ("fit", "refine", "fit+butterworth", "fit-true-height"),
        )
        lines.append("")
    p2s = _section(saved, "pose2sim")
    if p2s:
        from acc_pose2sim import document as p2s_doc

        lines += [*p2s_doc(p2s), "", f"Run {_ran(saved, 'pose2sim')}.", ""]
    real = _section(saved, "real")
    if real:
        from acc_real import document_clips

        lines += [*document_clips(real["clips"]), "", f"Run {_ran(saved, 'real')}.", ""]
    coco = _section(saved, "coco")
    if coco:
        from acc_real import document_coco

        lines += [*document_coco(coco), "", f"Run {_ran(saved, 'coco')}.", ""]
    sections = ("synthetic", "unseen", "pose2sim", "real", "coco")
    missing = [s for s in sections if not _section(saved, s)]
    if missing:
        lines += [f"Sections not run or without their data here: {', '.join(missing)}.", ""]
    lines += [
        "## Reading these numbers",
        "",
        "- Synthetic sequences are our own renders of our own body model: shape and keypoint",
        "  definitions match exactly, while the detector (MediaPipe's networks) was trained on",
        "  real people. The unseen CMU motions keep that, but their poses were never looked at.",
        "- The Pose2Sim pseudo ground truth is triangulated from the same detector's 2D, so its",
        "  errors are shared with monocap's input. It marks the detector's points, not the",
        "  body model's joint centres (its hips and shoulders sit elsewhere), so it is scored",
        "  against the detector's own points on the fitted model, which fit compared with the",
        "  detections (until session 10 the model's keypoints were, which added a systematic",
        "  offset to every MPJPE there).",
        "- For context only: the paper reports MPJPE 58.3 mm on Human3.6M and 63.0 mm on its",
        "  Panoptic Studio test set. Different data, protocols and networks: not comparable.",
    ]
    return lines


def readme_block(saved: dict) -> list[str]:
    """The README's generated lines (the summary, pointing at docs/accuracy.md)."""
    return [
        BEGIN,
        "Measured by `make accuracy` ([docs/accuracy.md](docs/accuracy.md)):",
        "",
        *summary(saved),
        END,
    ]


def update_readme(path: Path, block: list[str]) -> None:
    """Replace the README's block between the markers (which must be there)."""
    text = path.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{path}: no accuracy block ({BEGIN} ... {END}) to fill")
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    path.write_text(head + "\n".join(block) + tail)


def contact_sheets(saved: dict, roots: list[Path], docs: Path) -> None:
    """The contact sheets of the synthetic and unseen sequences, from the first of
    ``roots`` (work folders) that holds each section's clips."""
    from acc_synthetic import contact_sheet

    for section, image in (
        ("synthetic", "accuracy_frames.jpg"),
        ("unseen", "accuracy_unseen_frames.jpg"),
    ):
        res = _section(saved, section)
        if not res:
            continue
        names = list(res["results"] if section == "unseen" else res)
        for root in roots:
            if all((root / section / n / "clip" / "frames").is_dir() for n in names):
                contact_sheet(root / section, names, docs / image)
                break
