"""The quality report: one self-contained HTML page that says whether a capture worked.

:func:`frame_rows` gathers one row per selected frame from the work directory (person
present, hands and face found, reprojection error, jitter, fallbacks, failures);
:func:`render_html` turns rows, plots and overlay thumbnails into a page whose images are
embedded as data URIs, so the file can be mailed or opened anywhere.
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from monocap.body import load_body_model, skin_mesh
from monocap.detect.people import persons
from monocap.export.sequence import load_sequence
from monocap.io.sources import Frame, FrameSource
from monocap.io.workdir import Freshness, WorkDir
from monocap.render import project_points
from monocap.track.records import fit_persons
from monocap.viz.overlay import OverlayStyle, draw_mesh, person_color, tag
from monocap.viz.series import stage_people

# A keypoint group counts as found when its mean confidence reaches this.
FOUND = 0.3
# Per-frame jitter above this (mm/frame^2 at the body keypoints) is highlighted.
JITTER_WARN_MM = 40.0
# Body reprojection error above this fraction of the person's box is highlighted.
REPROJ_WARN = 0.05


@dataclass
class FrameRow:
    """One frame's quality, as the report's table shows it (NaN / None: not available)."""

    index: int
    detected: bool = False
    presence: float = float("nan")
    L_hand: bool = False
    R_hand: bool = False
    face: bool = False
    reproj_px: float = float("nan")
    box_px: float = float("nan")
    jitter_mm: float = float("nan")
    status: str = ""
    failed: dict[str, str] = field(default_factory=dict)
    person: int | None = None  # track id, with several people (docs/multi.md)

    @property
    def problems(self) -> list[str]:
        out = [f"{stage} failed: {msg}" for stage, msg in self.failed.items()]
        if not self.detected and "detect" not in self.failed:
            out.append("not detected yet")
        elif self.presence == 0:
            out.append("no person")
        if self.reproj_px > REPROJ_WARN * self.box_px:
            out.append("large reprojection error")
        if self.jitter_mm > JITTER_WARN_MM:
            out.append("jitter")
        if self.status == "fallback":
            out.append("refine fell back to fit")
        return out


def _mean_conf(rec: dict, key: str) -> float:
    v = rec.get(key)
    return float(np.nanmean(v)) if v is not None and np.size(v) else 0.0


def _people_of(rec: dict | None, multi_reader) -> dict[int | None, dict]:
    """``{track id: that person's fields}`` of a record of several people; ``{None: rec}``
    of a one-person record (its rows have no person column); ``{}`` without a record."""
    if rec is None:
        return {}
    if "person_ids" not in rec:
        return {None: rec}
    return dict(multi_reader(rec))


def frame_rows(work: WorkDir, stage: str | None) -> list[FrameRow]:
    """Rows for the work directory's selected frames; ``stage`` gives errors and jitter.
    With records of several people (docs/multi.md) each frame has a row per person found
    in it (``FrameRow.person``), a frame without anybody one row."""
    selected = work.read_meta().selected()
    rows: list[FrameRow] = []
    rows_at: dict[int, list[FrameRow]] = {}
    fresh = Freshness(work)  # out-of-date results show as none
    # body keypoints (18, 3) per (person, frame), for the jitter
    body: dict[tuple[int | None, int], np.ndarray] = {}
    for index in selected:
        failed = {}
        for s in ("detect", "fit", "refine"):
            msg = work.read_failure(s, index)
            if msg is not None:
                failed[s] = msg
        det = work.read_current("detect", index, None, fresh)
        dets = _people_of(det, persons)
        stage_rec = None if stage is None else work.read_current(stage, index, None, fresh)
        fits = _people_of(stage_rec, fit_persons)
        ids = sorted({*dets, *fits} - {None}) or [None]
        for pid in ids:
            row = FrameRow(index, failed=dict(failed), person=pid)
            rows.append(row)
            rows_at.setdefault(index, []).append(row)
            if det is not None:
                row.detected = True
                d = dets.get(pid)
                row.presence = float(d.get("presence", np.nan)) if d is not None else 0.0
                if d is not None:
                    row.L_hand = _mean_conf(d, "L_hand_conf") >= FOUND
                    row.R_hand = _mean_conf(d, "R_hand_conf") >= FOUND
                    row.face = _mean_conf(d, "face_conf") >= FOUND
            rec = fits.get(pid)
            if rec is None:
                continue
            row.reproj_px = float(rec["reproj_px"][0]) if "reproj_px" in rec else np.nan
            row.box_px = float(rec.get("box_px", np.nan))
            row.status = str(rec.get("refine_status", ""))
            if "keypoints" in rec:
                body[(pid, index)] = rec["keypoints"][: int(rec["keypoint_starts"][1])]
    for prev, index, nxt in zip(selected, selected[1:], selected[2:], strict=False):
        for row in rows_at.get(index, ()):
            pts = [body.get((row.person, f)) for f in (prev, index, nxt)]
            if all(p is not None for p in pts):
                acc = pts[0] - 2 * pts[1] + pts[2]
                row.jitter_mm = float(1000 * np.linalg.norm(acc, axis=1).mean())
    return rows


def thumbnails(work: WorkDir, source: FrameSource, stage: str, n: int) -> list[tuple[int, str]]:
    """(frame index, JPEG data URI) of the mesh over up to ``n`` frames spread evenly. With
    several people (docs/multi.md) every person of the frame is drawn in its own colour
    with its track number, as ``monocap render`` draws them."""
    if n <= 0:
        return []
    people = stage_people(work, stage)
    seqs = [(pid, load_sequence(work, stage, person=pid)) for pid in people]
    frames = sorted({int(f) for _, seq in seqs for f in seq.frames})
    pick = np.unique(np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int))
    names = seqs[0][1].names("model")
    model = load_body_model(names[0] if names and names[0] != "adam" else "default")
    camera = work.read_meta().camera
    where = [{int(f): k for k, f in enumerate(seq.frames)} for _, seq in seqs]
    out = []
    for item in source.iter_frames([frames[i] for i in pick]):
        if not isinstance(item, Frame):
            continue
        image, tags = item.image, []
        for (pid, seq), at in zip(seqs, where, strict=True):
            if item.index not in at:
                continue
            verts = skin_mesh(model, seq.params(at[item.index]))
            look = None if pid is None else OverlayStyle(color=person_color(pid))
            image = draw_mesh(image, verts, model.faces, camera, look)
            if pid is not None:
                uv = project_points(verts, camera)
                tags.append((pid, uv[np.argmin(uv[:, 1])]))
        for pid, top in tags:
            image = tag(image, str(pid), (float(top[0]), float(top[1])), person_color(pid))
        out.append((item.index, image_uri(image)))
    return out


def image_uri(image: np.ndarray, max_side: int = 320, quality: int = 85) -> str:
    """A BGR image as a JPEG data URI, scaled down to ``max_side`` pixels."""
    h, w = image.shape[:2]
    s = min(1.0, max_side / max(h, w))
    if s < 1.0:
        image = cv2.resize(image, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("cannot encode a thumbnail")
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode()


def file_uri(path: Path) -> str:
    """A PNG file as a data URI."""
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode()


def _fmt(x: float, digits: int = 1) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def _yes(flag: bool) -> str:
    return "✓" if flag else "·"


_CSS = """
body{font-family:system-ui,sans-serif;margin:2em;color:#222;max-width:1200px}
h1{font-size:1.5em} h2{font-size:1.15em;margin-top:1.6em}
table{border-collapse:collapse;font-size:.85em} td,th{padding:2px 8px;text-align:right}
th{background:#eee} tr.bad{background:#fde2e2} td.l{text-align:left}
.thumbs img{margin:3px;border:1px solid #ccc} .plots img{max-width:49%}
.ok{color:#1a7f37} .warn{color:#b35900}
"""


def render_html(
    title: str,
    summary: list[tuple[str, str]],
    stage_counts: list[tuple],
    plots: list[Path],
    thumbs: list[tuple[int, str]],
    rows: list[FrameRow],
    sections: tuple[str, ...] = (),
) -> str:
    """The report page (every image inline); ``sections`` are HTML blocks put before the
    per-frame table (e.g. :func:`eval_section`)."""
    esc = html.escape
    bad = [r for r in rows if r.problems]
    verdict = (
        "<p class='ok'>No frame shows a problem.</p>"
        if not bad
        else f"<p class='warn'>{len({r.index for r in bad})} of {len({r.index for r in rows})} "
        "frames show a problem "
        "(highlighted below).</p>"
    )
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>{esc(title)}</title>",
        f"<style>{_CSS}</style></head><body><h1>{esc(title)}</h1>",
        verdict,
        "<table>",
    ]
    parts += [
        f"<tr><td class='l'>{esc(k)}</td><td class='l'>{esc(v)}</td></tr>" for k, v in summary
    ]
    parts.append(
        "</table><h2>Stages</h2><table><tr><th>stage</th><th>done</th>"
        "<th>failed</th><th>missing</th></tr>"
    )
    parts += [
        f"<tr><td class='l'>{esc(s)}</td><td>{d}</td><td>{f}</td><td>{m}</td></tr>"
        for s, d, f, m in stage_counts
    ]
    parts.append("</table>")
    if thumbs:
        parts.append("<h2>Overlays</h2><div class='thumbs'>")
        parts += [f"<img src='{uri}' title='frame {i}' alt='frame {i}'>" for i, uri in thumbs]
        parts.append("</div>")
    if plots:
        parts.append("<h2>Plots</h2><div class='plots'>")
        parts += [f"<img src='{file_uri(p)}' alt='{esc(p.name)}'>" for p in plots]
        parts.append("</div>")
    parts += list(sections)
    tracks = any(r.person is not None for r in rows)  # several people: a track column
    parts.append(
        "<h2>Frames</h2><table><tr><th>frame</th>"
        + ("<th>track</th>" if tracks else "")
        + "<th>person</th><th>left hand</th>"
        "<th>right hand</th><th>face</th><th>body error (px)</th>"
        "<th>jitter (mm/frame²)</th><th>refine</th><th class='l'>problems</th></tr>"
    )
    for r in rows:
        cls = " class='bad'" if r.problems else ""
        track = ("" if r.person is None else f"<td>{r.person}</td>") if tracks else ""
        if tracks and r.person is None:
            track = "<td>–</td>"
        parts.append(
            f"<tr{cls}><td>{r.index}</td>{track}<td>{_fmt(r.presence, 2)}</td>"
            f"<td>{_yes(r.L_hand)}</td><td>{_yes(r.R_hand)}</td><td>{_yes(r.face)}</td>"
            f"<td>{_fmt(r.reproj_px)}</td><td>{_fmt(r.jitter_mm)}</td><td>{esc(r.status)}</td>"
            f"<td class='l'>{esc('; '.join(r.problems))}</td></tr>"
        )
    parts.append("</table></body></html>")
    return "\n".join(parts)


def eval_section(checks: dict) -> str:
    """The figures of ``monocap eval WORK`` without ground truth (a ``StageCheck`` per stage
    name, :mod:`monocap.evaluate.selfcheck_work`) as an HTML table, one row per stage."""
    esc = html.escape
    head = (
        "stage",
        "fitted",
        "failed",
        "fallback",
        "body 2D px median (p90)",
        "hands 2D px",
        "feet 2D px",
        "face 2D px",
        "body accel mm/frame²",
        "bone length std mm (median)",
        "foot skate mm/frame",
        "ground penetration mm",
    )
    parts = [
        "<h2>Consistency (no ground truth)</h2>",
        "<p>As <code>monocap eval WORK</code> writes them to eval-self.json (docs/eval.md): "
        "distance of the model's projection to the detections, acceleration of "
        "root-relative keypoints, spread of bone lengths, foot skating and ground "
        "penetration.</p><table><tr>",
        "".join(f"<th>{esc(h)}</th>" for h in head),
        "</tr>",
    ]
    for name, c in checks.items():
        r = c.reprojection_px
        cells = [
            f"{c.fitted}/{c.frames}",
            str(c.failed),
            str(c.fallback),
            *(f"{_fmt(r[g].median)} ({_fmt(r[g].p90)})" for g in ("body", "hands", "feet", "face")),
            _fmt(c.accel_mm["body"], 2),
            _fmt(c.bone_std_median_mm),
            _fmt(c.feet.skate_mm_per_frame),
            _fmt(c.feet.penetration_mm),
        ]
        parts.append(
            f"<tr><td class='l'>{esc(name)}</td>"
            + "".join(f"<td>{x}</td>" for x in cells)
            + "</tr>"
        )
    parts.append("</table>")
    return "\n".join(parts)
