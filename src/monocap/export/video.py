"""``render_work``: the fitted mesh over the source frames, as a video or PNG frames.

Every selected frame of the range is written, so the overlay keeps the video's timing;
frames without a result show the plain frame labelled "no <stage> result". Outputs:

- ``.mp4``: MPEG-4 Part 2 (``mp4v``), the MP4 codec OpenCV's pip wheels can encode (their
  FFmpeg has no H.264 encoder: ``avc1``/``H264`` fail to open); players and browsers other
  than some Safari versions play it;
- ``.avi``: Motion-JPEG (``MJPG``), larger, frame-exact;
- ``.png`` or no extension: a folder ``NAME/`` of ``NNNNNN.png`` (lossless).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from monocap.body import BodyModel, skin_mesh
from monocap.body.keypoints import point_set, points_forward
from monocap.detect.people import is_multi, persons
from monocap.errors import (
    FrameError,
    NoFrames,
    SourceNotFound,
    SourceUnreadable,
    UsageError,
    WorkDirMismatch,
)
from monocap.export.sequence import (
    FrameRange,
    StageSequence,
    load_sequence,
    pick_stage,
    sequence_people,
)
from monocap.export.target import DEFAULT_FPS, check_model, check_writable
from monocap.fit.measurements import DETECT_FIELDS, from_detect
from monocap.io.npz import write_bytes_atomic
from monocap.io.output import check_video, frame_files, refuse_own_paths, staged_file, staged_folder
from monocap.io.sources import open_source
from monocap.io.workdir import WorkDir
from monocap.render import project_points
from monocap.track.visibility import multi_fields
from monocap.viz import overlay

log = logging.getLogger(__name__)

VIDEO_CODECS: dict[str, str] = {".mp4": "mp4v", ".avi": "MJPG"}


@dataclass(frozen=True)
class RenderResult:
    """What ``render_work`` wrote: ``written`` frames, of which ``with_mesh`` had a result."""

    target: Path
    kind: str
    stage: str
    written: tuple[int, ...]
    with_mesh: tuple[int, ...]
    unreadable: tuple[int, ...]
    size: tuple[int, int]
    fps: float

    def summary(self) -> str:
        missing = len(self.written) - len(self.with_mesh)
        line = (
            f"render: {len(self.written)} frames ({self.size[0]}x{self.size[1]}, "
            f"{self.fps:g} fps) of {self.stage} -> {self.target} ({self.kind})"
        )
        if missing:
            line += f"; {missing} without a result shown plain"
        if self.unreadable:
            line += f"; {len(self.unreadable)} source frames unreadable"
        return line


def output_kind(target: Path) -> tuple[str, Path]:
    """(``"mp4"`` | ``"avi"`` | ``"png"``, the file or folder to write)."""
    suffix = target.suffix.lower()
    if suffix in VIDEO_CODECS:
        return suffix[1:], target
    if suffix in (".png", ""):
        return "png", target.with_suffix("")
    raise UsageError(f"--to {target}: use .mp4, .avi, or .png / a folder name for PNG frames")


class FrameSink:
    """Writes composed frames to a video (OpenCV VideoWriter) or a folder of PNGs.

    ``path`` is a temporary file or folder (see :func:`_staged_sink`); :meth:`close` checks
    that the video holds every frame written, since OpenCV's writer fails silently.
    """

    def __init__(self, kind: str, path: Path, fps: float) -> None:
        self.kind, self.path, self.fps = kind, path, fps
        self.writer: cv2.VideoWriter | None = None
        self.size: tuple[int, int] | None = None
        self.count = 0

    def write(self, index: int, image: np.ndarray) -> None:
        self.count += 1
        if self.kind == "png":
            ok, png = cv2.imencode(".png", image)
            if not ok:
                raise RuntimeError("OpenCV could not encode a PNG")
            write_bytes_atomic(self.path / f"{index:06d}.png", png.tobytes())
            self.size = (image.shape[1], image.shape[0])
            return
        if self.writer is None:
            # MPEG-4 wants even sizes; one padded row or column is invisible.
            self.size = (image.shape[1] + image.shape[1] % 2, image.shape[0] + image.shape[0] % 2)
            fourcc = cv2.VideoWriter_fourcc(*VIDEO_CODECS[f".{self.kind}"])
            self.writer = cv2.VideoWriter(str(self.path), fourcc, self.fps, self.size)
            if not self.writer.isOpened():
                raise UsageError(
                    f"OpenCV cannot write {self.path.suffix} video with codec "
                    f"{VIDEO_CODECS[f'.{self.kind}']}; try .avi or PNG frames"
                )
        h, w = image.shape[:2]
        if (w, h) != self.size:
            image = cv2.copyMakeBorder(
                image, 0, self.size[1] - h, 0, self.size[0] - w, cv2.BORDER_REPLICATE
            )
        self.writer.write(image)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
            self.writer = None

    def check(self, target: Path) -> None:
        """Raise unless the finished video holds the ``count`` frames written to it."""
        if self.kind == "png" or self.count == 0:
            return
        check_video(self.path, self.count, target)


PNG_FILES = frame_files("png")


@contextmanager
def _staged_sink(kind: str, out: Path, fps: float) -> Iterator[FrameSink]:
    """A sink writing to a temporary name; ``out`` is replaced only when all went well."""
    if kind == "png":
        with staged_folder(out, PNG_FILES) as tmp:
            sink = FrameSink(kind, tmp, fps)
            try:
                yield sink
            finally:
                sink.close()
        return
    with staged_file(out) as tmp:
        sink = FrameSink(kind, tmp, fps)
        try:
            yield sink
        finally:
            sink.close()
        sink.check(out)


def model_keypoints(model: BodyModel, seq: StageSequence, i: int) -> dict[str, np.ndarray]:
    """The model's keypoints (K, 3) camera metres of frame ``i``, split by group."""
    groups = seq.names("keypoint_groups")
    kp, starts = seq.field("keypoints"), seq.field("keypoint_starts")
    if not groups or kp is None or starts is None:
        groups = tuple(model.keypoints)
        pts = points_forward(model, seq.params(i), point_set(model, groups))
        starts_i = np.cumsum([0] + [len(model.keypoints[g].names) for g in groups])
    else:
        pts, starts_i = kp[i], starts[i]
    return {g: pts[starts_i[k] : starts_i[k + 1]] for k, g in enumerate(groups)}


def detected_keypoints(
    work: WorkDir, index: int, min_conf: float = 0.3, person: int | None = None
) -> dict[str, np.ndarray]:
    """The detect stage's confident 2D keypoints of a frame (nan where not confident): of
    the flat person, or of track ``person`` of a record of several people."""
    fields = DETECT_FIELDS if person is None else multi_fields(DETECT_FIELDS)
    rec = work.read_current("detect", index, fields)
    if rec is not None and person is not None:
        rec = next((p for pid, p in persons(rec) if pid == person), None) if is_multi(rec) else rec
    if rec is None:
        return {}
    meas = from_detect(rec)
    return {
        g: np.where((k.conf >= min_conf)[:, None], k.uv, np.nan) for g, k in meas.keypoints.items()
    }


def render_work(
    work_dir: Path,
    target: Path,
    model: BodyModel,
    stage: str | None = None,
    frames: FrameRange | None = None,
    side_view: bool = False,
    keypoints: bool = False,
    fps: float | None = None,
    style: overlay.OverlayStyle | None = None,
    progress: bool = False,
    person: int | None = None,
) -> RenderResult:
    """Draw ``stage``'s mesh (default refine, else fit) over WORK's frames into ``target``.

    With several people (docs/multi.md) every person is drawn in its own colour with its
    track number over its head, or only track ``person``.
    """
    kind, out = output_kind(Path(target))
    check_writable(out, kind == "png")
    work = WorkDir(work_dir)
    meta = work.read_meta()
    refuse_own_paths(out, work, meta.source.get("path"))
    stage_name = pick_stage(work, stage)
    people = sequence_people(work, stage_name, frames)
    if person is not None and person not in (people or [0]):
        listed = ", ".join(str(p) for p in (people or [0]))
        raise UsageError(f"--person {person}: {stage_name} has no such person (people: {listed})")
    if people is None:
        seqs = [(None, load_sequence(work, stage_name, frames))]
    else:
        chosen = people if person is None else [person]
        seqs = [(p, load_sequence(work, stage_name, frames, person=p)) for p in chosen]
    for _, seq in seqs:
        check_model(model, seq)
    seq = seqs[0][1]
    tagged = people is not None and person is None
    try:
        src = open_source(meta.source["path"], fps=meta.fps or None, max_pixels=meta.max_pixels)
    except (SourceNotFound, SourceUnreadable, NoFrames) as err:
        raise type(err)(f"render draws over the work directory's source frames: {err}") from err
    if src.info.fingerprint != meta.source["fingerprint"]:
        raise WorkDirMismatch(
            f"the source {meta.source['path']} changed since {work.root} was made"
        )
    rng = FrameRange() if frames is None else frames
    present = {int(i) for _, s in seqs for i in s.frames}
    wanted = sorted({i for i in meta.selected() if i in rng} | present)
    rate = fps if fps and fps > 0 else (meta.fps if meta.fps > 0 else DEFAULT_FPS)
    where = [{int(f): k for k, f in enumerate(s.frames)} for _, s in seqs]
    cam = meta.camera
    written, meshed, unreadable = [], [], []
    with _staged_sink(kind, out, rate) as sink:
        items = zip(wanted, src.iter_frames(wanted), strict=True)
        for index, item in tqdm(
            items, total=len(wanted), desc="render", unit="frame", disable=not progress
        ):
            if isinstance(item, FrameError):
                log.warning("frame %d: %s", index, item)
                unreadable.append(index)
                continue
            image = item.image
            side = None
            here = [
                (pid, sq, w[index]) for (pid, sq), w in zip(seqs, where, strict=True) if index in w
            ]
            if not here:
                image = overlay.label(image, f"{index}: no {seq.stage} result")
                if side_view:
                    side = np.full_like(image, overlay.SIDE_BACKGROUND)
            else:
                meshes = []
                for pid, sq, k in here:
                    verts = skin_mesh(model, sq.params(k))
                    meshes.append(verts)
                    look = style
                    if tagged:
                        base = style or overlay.OverlayStyle()
                        look = replace(base, color=overlay.person_color(pid))
                    image = overlay.draw_mesh(image, verts, model.faces, cam, look)
                    if keypoints:
                        uv = {
                            g: project_points(p, cam)
                            for g, p in model_keypoints(model, sq, k).items()
                        }
                        radius = max(2, round(image.shape[0] / 270))  # ~4 px dots on 1080p
                        rings = detected_keypoints(work, index, person=pid)
                        image = overlay.draw_keypoints(image, uv, rings, radius)
                if tagged:
                    for (pid, _, _), verts in zip(here, meshes, strict=True):
                        uv = project_points(verts, cam)
                        top = uv[np.argmin(uv[:, 1])]
                        image = overlay.tag(
                            image, str(pid), (top[0], top[1]), overlay.person_color(pid)
                        )
                if side_view:
                    w, h = image.shape[1], image.shape[0]
                    n_v = len(meshes[0])
                    faces = np.concatenate([model.faces + n_v * m for m in range(len(meshes))])
                    side = overlay.side_panel(np.concatenate(meshes), faces, cam, (w, h), style)
                image = overlay.label(image, str(index))
                meshed.append(index)
            sink.write(index, overlay.compose(image, side))
            written.append(index)
        if not written:
            # Raised inside: an earlier overlay at ``out`` stays as it was.
            raise SourceUnreadable(
                f"none of the {len(wanted)} source frames could be read from {meta.source['path']}"
            )
    return RenderResult(
        target=out,
        kind=kind,
        stage=seq.stage,
        written=tuple(written),
        with_mesh=tuple(meshed),
        unreadable=tuple(unreadable),
        size=sink.size or (0, 0),
        fps=rate,
    )
