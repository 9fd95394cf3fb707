"""Shared by the sections of tools/accuracy.py: running monocap, the result cache, formats.

monocap runs in this process through its library API (:mod:`monocap.pipeline`), the
functions under the CLI commands, so the files are those the commands would write.

The cache keeps one JSON per sequence under ``WORK/cache/<section>/<name>.json`` with the
key it was computed for: a digest of the sequence's specification, its input files (size
and first/last MiB) and monocap's code and data (every file under ``src/monocap``) and the
networks' manifest. A rerun recomputes only the sequences whose key changed, so after a
change to fit every sequence is redone, and after a crash only the missing ones.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from monocap import pipeline

REPO = Path(__file__).resolve().parents[1]


def checked(summary: pipeline.StageSummary | pipeline.RunSummary) -> None:
    """Fail loudly, as the commands exit 13, when a stage could process no frame."""
    stages = summary.stages if isinstance(summary, pipeline.RunSummary) else (summary,)
    for st in stages:
        if st.all_failed:
            first = min(st.failed)
            raise SystemExit(
                f"{st.stage} failed on every frame of {st.directory.parent} "
                f"(frame {first}: {st.failed[first]})"
            )


def stage_options(command: str, args: Sequence[str]):
    """Options written as for the command line (``["--pof-source", "lifter"]``), parsed as
    ``monocap COMMAND`` parses them, into its options dataclass (``pipeline.FitOptions``,
    ...): for tools that take a stage's options as text. Run controls (``--force``) are
    not options."""
    import inspect

    import typer

    from monocap.cli import detect, fit, refine, synth
    from monocap.cli import eval as eval_cli
    from monocap.cli.app import app

    builders = {
        "detect": detect.detect_options,
        "fit": fit.fit_options,
        "refine": refine.refine_options,
        "synth": synth.synth_options,
        "eval": eval_cli.eval_options,
    }
    build = builders[command]
    # Every one of these commands takes one argument (SOURCE, WORK or OUT) before them.
    params = typer.main.get_command(app).commands[command].make_context(command, ["_", *args])
    return build(**{n: params.params[n] for n in inspect.signature(build).parameters})


def linked_work(source: Path, target: Path, stages: Sequence[str] = ("detect",)) -> Path:
    """``target`` made afresh as a work directory with ``source``'s meta.json and links to
    its ``stages`` folders (results shared, not copied), so other options can be run there."""
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    shutil.copy2(source / "meta.json", target / "meta.json")
    for stage in stages:
        (target / stage).symlink_to((source / stage).resolve())
    return target


def stage_predictions(work: Path):
    """A work directory's meta, its selected frames ``(F,)`` and the predictions of fit,
    fit + the 6 Hz Butterworth baseline and refine (``monocap.evaluate.predictions``)."""
    import numpy as np

    from monocap.evaluate.predictions import load_predictions
    from monocap.evaluate.selfcheck_work import filtered
    from monocap.io.workdir import WorkDir

    meta = WorkDir(work).read_meta()
    frames = np.asarray(meta.selected())
    cam = np.array([meta.camera.fx, meta.camera.fy, meta.camera.cx, meta.camera.cy])
    fit = load_predictions(work, "fit", frames)
    preds = {
        "fit": fit,
        "butterworth": filtered(fit, cam, meta.fps),
        "refine": load_predictions(work, "refine", frames),
    }
    return meta, frames, preds


def file_digest(path: Path) -> str:
    """Size and the first and last MiB of a file, hashed (as monocap fingerprints sources)."""
    h = hashlib.sha256()
    size = path.stat().st_size
    h.update(str(size).encode())
    with open(path, "rb") as f:
        h.update(f.read(1 << 20))
        if size > 1 << 20:
            f.seek(max(size - (1 << 20), 0))
            h.update(f.read())
    return h.hexdigest()[:16]


def code_digest() -> str:
    """Every file of src/monocap (code, body model, lifter) and the networks' manifest."""
    h = hashlib.sha256()
    for p in sorted((REPO / "src" / "monocap").rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(REPO)).encode())
            h.update(p.read_bytes())
    from monocap.nets.store import resolve_models_dir

    manifest = resolve_models_dir(None) / "manifest.json"
    if manifest.is_file():
        h.update(manifest.read_bytes())
    return h.hexdigest()[:16]


class Cache:
    """Per-sequence results keyed by their inputs (module docstring)."""

    def __init__(self, root: Path, enabled: bool = True) -> None:
        self.root = root / "cache"
        self.enabled = enabled
        self.code = code_digest()

    def key(self, spec: dict) -> str:
        text = json.dumps({"spec": spec, "code": self.code}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def files_key(self, paths: list[Path]) -> list[str]:
        return [file_digest(p) for p in paths]

    def _path(self, section: str, name: str) -> Path:
        return self.root / section / f"{name}.json"

    def get(self, section: str, name: str, spec: dict) -> dict | None:
        """The stored result of this specification, or None."""
        path = self._path(section, name)
        if not self.enabled or not path.is_file():
            return None
        saved = json.loads(path.read_text())
        return saved["result"] if saved.get("key") == self.key(spec) else None

    def put(self, section: str, name: str, spec: dict, result: dict) -> None:
        path = self._path(section, name)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"key": self.key(spec), "spec": spec, "result": result}))
        os.replace(tmp, path)


def fmt(v, digits: int = 1, percent: bool = False) -> str:
    """A number for a table: ``-`` when missing."""
    if v is None or (isinstance(v, float) and v != v):
        return "-"
    return f"{100 * v:.0f}%" if percent else f"{v:.{digits}f}"


def mean(values: list) -> float | None:
    """Mean of the values that are not None (None when none is)."""
    vals = [v for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


def capture(
    source: Path,
    work: Path,
    cache: Cache,
    options: pipeline.DetectOptions | None = None,
    *,
    refine: bool = True,
) -> None:
    """``pipeline.run`` (``monocap run SOURCE --out WORK --force``) with detect's
    ``options``, unless WORK already holds a run of the same source, options and code
    (``WORK/.accuracy-key``); shared by sections."""
    options = options or pipeline.DetectOptions()
    spec = {
        "source": str(source),
        "digest": _source_digest(source),
        "detect": dataclasses.asdict(options),
        "refine": refine,
    }
    key = cache.key(spec)
    marker = work / ".accuracy-key"
    if marker.is_file() and marker.read_text() == key:
        return
    # jobs=2 as `monocap run` does by default: refine windows beside fit, the same files.
    checked(pipeline.run(source, work, options, with_refine=refine, force=True, jobs=2))
    marker.write_text(key)


def _source_digest(source: Path) -> list[str]:
    if source.is_dir():
        return [file_digest(p) for p in sorted(source.iterdir()) if p.is_file()]
    return [file_digest(source)]
