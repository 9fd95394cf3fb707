"""``export_work``: one stage's sequence to a file, the format chosen by the extension.

========  ===============================================================================
.glb      skinned mesh + skeleton + 52 ARKit morph targets + animation (:mod:`.glb`)
.fbx      the same through Blender's FBX exporter, when bpy is installed (:mod:`.fbx`)
.bvh      skeleton with the fitted shape's offsets, per-frame rotations (:mod:`.bvh`)
.obj      a folder ``NAME/`` of per-frame meshes ``NNNNNN.obj`` with UVs (:mod:`.mesh`)
.ply      the same as binary PLY
.csv      Live Link Face blendshape weights (:mod:`.livelink`)
.json     per-frame joints, keypoints and parameters (:mod:`.data`)
.npz      the same as arrays
========  ===============================================================================

Partial sequences export the frames that exist; the result lists the gaps (BVH, which has
one fixed frame time, fills them by interpolation and says which it filled).
"""

from __future__ import annotations

import logging
import math
import os
import re
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from monocap.body.model import BodyModel
from monocap.errors import PermissionDenied, UsageError
from monocap.export import bvh, data, fbx, glb, livelink, mesh
from monocap.export.people import merge_glbs, person_path
from monocap.export.rig import fill_gaps, rig_motion
from monocap.export.sequence import (
    FrameRange,
    StageSequence,
    format_ranges,
    load_sequence,
    pick_stage,
    sequence_people,
)
from monocap.io.npz import write_bytes_atomic, write_npz
from monocap.io.output import refuse_own_paths, staged_folder
from monocap.io.workdir import WorkDir

log = logging.getLogger(__name__)

FORMATS: dict[str, str] = {
    ".glb": "glb",
    ".fbx": "fbx",
    ".bvh": "bvh",
    ".obj": "obj",
    ".ply": "ply",
    ".csv": "csv",
    ".json": "json",
    ".npz": "npz",
}
FOLDER_FORMATS = ("obj", "ply")
INFLUENCE_FORMATS = ("glb", "fbx")
# Used when the work directory does not know its frame rate (images without --fps).
DEFAULT_FPS = 30.0


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote: ``files`` (the file, or a folder's per-frame files)."""

    target: Path
    kind: str
    stage: str
    frames: tuple[int, ...]
    gaps: tuple[int, ...]
    failed: dict[int, str]
    filled: tuple[int, ...]
    fps: float
    fps_assumed: bool
    files: tuple[Path, ...]
    # Several people (docs/multi.md): the track ids exported, one character each.
    people: tuple[int, ...] = ()

    def summary(self) -> str:
        """One line for the user: what, how many frames, which gaps."""
        span = f"{self.frames[0]}-{self.frames[-1]}" if self.frames else "none"
        line = (
            f"export: {len(self.frames)} frames ({span}) of {self.stage} -> {self.target}"
            f" ({self.kind}, {self.fps:g} fps{' assumed' if self.fps_assumed else ''})"
        )
        if self.gaps:
            line += f"; gaps: {format_ranges(self.gaps)}"
            if self.failed:
                line += f" ({len(self.failed)} failed)"
        if self.filled:
            line += f"; interpolated in the {self.kind.upper()}: {format_ranges(self.filled)}"
        if self.people:
            ids = ", ".join(str(p) for p in self.people)
            line += f"; people {ids}" + (
                f" in {len(self.files)} files" if len(self.files) > 1 else ""
            )
        return line


def format_of(target: Path) -> str:
    """The export format of ``target``'s extension; UsageError for unknown ones."""
    kind = FORMATS.get(Path(target).suffix.lower())
    if kind is None:
        raise UsageError(
            f"--to {target}: unknown format {Path(target).suffix or '(none)'!r}; "
            f"use one of {', '.join(FORMATS)}"
        )
    return kind


def output_path(target: Path, kind: str) -> Path:
    """The file to write, or for per-frame meshes the folder: ``NAME.obj`` -> ``NAME/``."""
    return target.with_suffix("") if kind in FOLDER_FORMATS else target


def check_writable(path: Path, folder: bool) -> None:
    """Fail early, before any work, when ``path`` cannot be written."""
    if not folder and path.is_dir():
        raise UsageError(f"--to {path}: is a directory; give a file name")
    if folder and path.exists() and not path.is_dir():
        raise UsageError(f"--to: {path} exists and is not a folder")
    probe = path if folder and path.is_dir() else path.parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise PermissionDenied(f"cannot write {path}: {probe} is not a writable folder")
    if path.exists() and not folder and not os.access(path, os.W_OK):
        raise PermissionDenied(f"cannot write {path}: the file is read-only")


def check_model(model: BodyModel, seq: StageSequence) -> None:
    """The sequence must come from ``model`` (same joints), or its numbers mean nothing."""
    names = seq.names("joint_names")
    if names and names != tuple(model.joint_names):
        used = seq.names("model")
        raise UsageError(
            f"the {seq.stage} results were made with body model {used[0] if used else '?'!r} "
            f"({len(names)} joints), not {model.name!r} ({model.n_joints} joints); "
            "pass the same --model as to monocap fit"
        )
    if seq.theta.shape[1:] != (model.n_joints, 3) or seq.sigma.shape[1] != model.n_expr:
        raise UsageError(f"the {seq.stage} parameters do not fit body model {model.name!r}")


def export_work(
    work_dir: Path,
    target: Path,
    model: BodyModel,
    stage: str | None = None,
    frames: FrameRange | None = None,
    fps: float | None = None,
    max_influences: int | None = None,
    up: str | None = None,
    timecode_start: str | None = None,
    helpers: bool = True,
    person: int | None = None,
) -> ExportResult:
    """Export ``stage`` (default: refine if present, else fit) of ``work_dir`` to ``target``.

    With several people (docs/multi.md) ``person`` exports that track alone; without it a
    ``.glb`` holds every person as its own character and the other formats write a file per
    person (:func:`monocap.export.people.person_path`).

    ``max_influences`` (glb, fbx) fits that many skinning influences per vertex; ``helpers``
    False (glb only) writes the model's influences with no helper joints; ``up``
    (``"y"`` / ``"z"``, obj and ply only) the meshes' vertical axis, default the format's;
    ``timecode_start`` (csv only, ``HH:MM:SS[.sss]``) the time of day of the first frame.
    """
    target = Path(target)
    kind = format_of(target)
    if max_influences is not None and not 1 <= max_influences <= 64:
        raise UsageError(f"--max-influences must be between 1 and 64, not {max_influences}")
    if max_influences is not None and kind not in INFLUENCE_FORMATS:
        raise UsageError(f"--max-influences applies to {', '.join(INFLUENCE_FORMATS)}, not .{kind}")
    if not helpers and kind != "glb":
        raise UsageError(f"--no-helpers applies to .glb, not .{kind}")
    if up is not None and kind not in FOLDER_FORMATS:
        raise UsageError(f"--up applies to .obj and .ply meshes, not .{kind} (fixed axes)")
    if up is not None and up not in {a.value for a in mesh.UpAxis}:
        raise UsageError(f"--up must be y or z, not {up!r}")
    if timecode_start is not None and kind != "csv":
        raise UsageError(f"--timecode-start applies to .csv (Live Link Face), not .{kind}")
    start = 0.0 if timecode_start is None else livelink.parse_time_of_day(timecode_start)
    if kind == "fbx":
        fbx.require_bpy()  # before any work: a missing extra is a one-line answer
    out = output_path(target, kind)
    check_writable(out, kind in FOLDER_FORMATS)
    work = WorkDir(work_dir)
    meta = work.read_meta()
    refuse_own_paths(out, work, meta.source.get("path"))
    stage_name = pick_stage(work, stage)
    people = sequence_people(work, stage_name, frames)
    if person is not None:
        have = people if people is not None else [0]
        if person not in have:
            listed = ", ".join(str(p) for p in have)
            raise UsageError(
                f"--person {person}: {stage_name} has no such person (people: {listed})"
            )
    elif people is not None:
        opts = {"fps": fps, "max_influences": max_influences, "up": up}
        opts.update(timecode_start=timecode_start, helpers=helpers)
        return _export_people(work_dir, target, model, stage_name, frames, people, opts)
    seq = load_sequence(work, stage_name, frames, person=None if people is None else person)
    check_model(model, seq)
    rate, assumed = _rate(fps, seq.fps)
    if seq.gaps:
        # INFO, not WARNING: the result (and the CLI's summary line) lists the gaps already.
        log.info(
            "%s: %d selected frames have no result (%s); exporting the %d that do",
            seq.stage,
            len(seq.gaps),
            seq.gap_text(),
            len(seq),
        )
    filled: tuple[int, ...] = ()
    files: tuple[Path, ...] = (out,)
    try:
        if kind in FOLDER_FORMATS:
            # Written aside and swapped in whole: no frame of an older export stays behind.
            with staged_folder(out, _mesh_files) as tmp:
                written = mesh.write_mesh_folder(tmp, model, seq, kind, up and mesh.UpAxis(up))
            files = tuple(out / p.name for p in written)
        elif kind == "fbx":
            out.parent.mkdir(parents=True, exist_ok=True)
            # FBX readers take every influence by default (the plain file is exact); for
            # readers of four (Unity at 4 bones), --max-influences 4 carries the helper
            # joints as bones with the four influences through them.
            keys = fbx.HELPER_KEYS if glb.helper_four_applies(model, max_influences) else 1
            content = _glb_content(
                model,
                seq,
                cam=meta.camera,
                fps=rate,
                image_size=meta.image_size,
                max_influences=max_influences,
                helpers=max_influences is not None,
                helper_four=True,
                # The helpers are keyed between frames as well, and the FBX baked as often.
                helper_keys=keys,
            )
            blob = glb.glb_bytes(model, content)
            span = seq.frames[-1] - seq.frames[0] + 1
            filled = tuple(
                int(i)
                for i in np.setdiff1d(np.arange(seq.frames[0], seq.frames[-1] + 1), seq.frames)
            )
            # Written beside the target, then renamed: a file on disk is complete or absent.
            partial = out.with_name(f".{out.name}.partial.fbx")
            try:
                fbx.glb_to_fbx(blob, partial, rate, int(span), keys_per_frame=keys)
                os.replace(partial, out)
            finally:
                partial.unlink(missing_ok=True)
        elif kind == "glb":
            out.parent.mkdir(parents=True, exist_ok=True)
            # Streamed: the helpers are baked and written a chunk of frames at a time.
            content = _glb_content(
                model,
                seq,
                cam=meta.camera,
                fps=rate,
                image_size=meta.image_size,
                max_influences=max_influences,
                helpers=helpers,
            )
            _write_stream_atomic(out, lambda fh: glb.write_glb(fh, model, content))
        elif kind == "npz":
            # An assumed rate would invent times: keep frame indices then (fps 0).
            write_npz(out, data.export_arrays(model, seq, meta.camera, None if assumed else rate))
        else:
            out.parent.mkdir(parents=True, exist_ok=True)
            blob, filled = _encode(
                kind, model, seq, cam=meta.camera, fps=rate, fps_assumed=assumed, start=start
            )
            write_bytes_atomic(out, blob)
    except PermissionError as err:
        raise PermissionDenied(f"cannot write {out}: {err.strerror or err}") from err
    return ExportResult(
        target=out,
        kind=kind,
        stage=seq.stage,
        frames=tuple(int(i) for i in seq.frames),
        gaps=seq.gaps,
        failed=seq.failed,
        filled=filled,
        fps=rate,
        fps_assumed=assumed,
        files=files,
    )


def _export_people(
    work_dir: Path,
    target: Path,
    model: BodyModel,
    stage: str,
    frames: FrameRange | None,
    people: list[int],
    opts: dict,
) -> ExportResult:
    """Every person of a work directory of several: one ``.glb`` of all the characters on
    one clock (:func:`monocap.export.people.merge_glbs`), or one file per person."""
    kind = format_of(target)
    if kind != "glb":
        results = [
            export_work(work_dir, person_path(target, p), model, stage, frames, **opts, person=p)
            for p in people
        ]
        return _combined(output_path(Path(target), kind), results, people)
    work = WorkDir(work_dir)
    meta = work.read_meta()
    seqs = [load_sequence(work, stage, frames, person=p) for p in people]
    for seq in seqs:
        check_model(model, seq)
    rate, assumed = _rate(opts["fps"], seqs[0].fps)
    t0 = min(int(seq.frames[0]) for seq in seqs)
    parts = []
    for k, (p, seq) in enumerate(zip(people, seqs, strict=True)):
        # One capture camera for the file: the first character's.
        size = meta.image_size if k == 0 else (0, 0)
        content = _glb_content(
            model,
            seq,
            cam=meta.camera,
            fps=rate,
            image_size=size,
            max_influences=opts["max_influences"],
            helpers=opts["helpers"],
        )
        blob = glb.glb_bytes(model, content)
        parts.append((p, blob, (int(seq.frames[0]) - t0) / rate))
    out = Path(target)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(out, merge_glbs(parts))
    except PermissionError as err:
        raise PermissionDenied(f"cannot write {out}: {err.strerror or err}") from err
    results = [
        ExportResult(
            out,
            kind,
            s.stage,
            tuple(int(i) for i in s.frames),
            s.gaps,
            s.failed,
            (),
            rate,
            assumed,
            (out,),
        )
        for s in seqs
    ]
    return _combined(out, results, people)


def _combined(target: Path, results: list[ExportResult], people: list[int]) -> ExportResult:
    """One result for the exports of several people: frames anyone has, gaps nobody fills."""
    frames = sorted({i for r in results for i in r.frames})
    gaps = sorted(set.intersection(*(set(r.gaps) for r in results)) - set(frames))
    failed = {i: m for r in results for i, m in r.failed.items() if i in gaps}
    files = tuple(dict.fromkeys(f for r in results for f in r.files))
    first = results[0]
    return ExportResult(
        target=target,
        kind=first.kind,
        stage=first.stage,
        frames=tuple(frames),
        gaps=tuple(gaps),
        failed=failed,
        filled=(),
        fps=first.fps,
        fps_assumed=first.fps_assumed,
        files=files,
        people=tuple(people),
    )


def _mesh_files(name: str) -> bool:
    """A file :func:`mesh.write_mesh_folder` writes (frames, the material and its texture)."""
    return (
        bool(re.fullmatch(r"\d{6,}\.(obj|ply)", name))
        or name == mesh.MTL_NAME
        or bool(re.fullmatch(r"material_?\d*\.(png|jpe?g)", name))
    )


def _rate(override: float | None, recorded: float) -> tuple[float, bool]:
    if override is not None:
        if not override > 0:
            raise UsageError(f"--fps must be positive, not {override}")
        return float(override), False
    if recorded > 0:
        return recorded, False
    # INFO: the summary line says "assumed"; result.fps_assumed tells library callers.
    log.info(
        "the work directory does not know its frame rate; assuming %g fps (pass --fps)", DEFAULT_FPS
    )
    return DEFAULT_FPS, True


def _gltf_camera(cam, image_size: tuple[int, int]) -> tuple[float, float] | None:
    """(yfov radians, aspect) of the capture camera; None without a known image size."""
    w, h = image_size
    if w <= 0 or h <= 0:
        return None
    return 2.0 * math.atan(h / (2.0 * cam.fy)), (w * cam.fy) / (h * cam.fx)


def _encode(
    kind: str,
    model: BodyModel,
    seq: StageSequence,
    *,
    cam,
    fps: float,
    fps_assumed: bool = False,
    start: float = 0.0,
) -> tuple[bytes, tuple[int, ...]]:
    """The bytes of a JSON, Live Link CSV or BVH file, and the frames BVH had to
    interpolate (the ``.glb`` is streamed: :func:`glb.write_glb`)."""
    if kind == "json":
        arrays = data.export_arrays(model, seq, cam, None if fps_assumed else fps)
        return data.json_text(arrays, seq.failed).encode(), ()
    if kind == "csv":
        text = livelink.livelink_csv(model, seq.frames, seq.sigma, seq.theta, fps, start)
        return text.encode(), ()
    if kind != "bvh":
        raise ValueError(f"not a single-file text format: {kind}")
    times = (seq.frames - seq.frames[0]) / fps
    motion = rig_motion(model, seq.theta, seq.t, seq.shape(), times)
    full, covered = fill_gaps(motion, seq.frames, fps)
    filled = tuple(int(i) for i in np.setdiff1d(covered, seq.frames))
    return bvh.bvh_text(full, fps).encode(), filled


def _glb_content(
    model: BodyModel,
    seq: StageSequence,
    *,
    cam,
    fps: float,
    image_size: tuple[int, int],
    max_influences: int | None,
    helpers: bool,
    helper_four: bool = False,
    helper_keys: int = glb.HELPER_KEYS,
) -> glb.GlbContent:
    """What the ``.glb`` of ``seq`` holds (the FBX is made from it too)."""
    times = (seq.frames - seq.frames[0]) / fps
    extras = {
        "monocap": {
            "stage": seq.stage,
            "fps": fps,
            "frames": [int(i) for i in seq.frames],
            "gaps": [int(i) for i in seq.gaps],
        }
    }
    return glb.GlbContent(
        rig_motion(model, seq.theta, seq.t, seq.shape(), times),
        seq.sigma,
        seq.shape(),
        extras,
        camera=_gltf_camera(cam, image_size),
        max_influences=max_influences,
        theta=seq.theta,
        helpers=helpers,
        helper_four=helper_four,
        helper_keys=helper_keys,
    )


def _write_stream_atomic(path: Path, write: Callable[[BinaryIO], None]) -> None:
    """``write`` into a temporary file beside ``path``, then rename it there: on disk the
    file is complete or absent (as :func:`monocap.io.npz.write_bytes_atomic`, for a file
    written in pieces)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are meant to be shared
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
