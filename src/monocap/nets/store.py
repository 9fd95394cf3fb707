"""The models folder: converted ``.onnx`` files plus ``manifest.json``, and opening them.

Folder: ``--models-dir``, else ``$MONOCAP_MODELS``, else ``$XDG_CACHE_HOME/monocap/models``
(``~/.cache/monocap/models``). ``monocap models fetch`` fills it (see ``monocap.nets.fetch``);
one folder on a shared file system can serve every node of a cluster.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

from monocap.errors import BadModelFile, ModelsMissing
from monocap.nets.catalog import BY_NAME
from monocap.nets.onnx_model import OnnxModel, RuntimeConfig

__all__ = [
    "MANIFEST",
    "Manifest",
    "ModelEntry",
    "OnnxModel",
    "RuntimeConfig",
    "default_models_dir",
    "open_model",
    "read_manifest",
    "resolve_models_dir",
]

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 1
FETCH_HINT = "run `monocap models fetch` (offline: `monocap models fetch --from WHEEL_OR_DIR`)"


@dataclass(frozen=True)
class TensorInfo:
    """A model input or output as the manifest records it."""

    name: str
    shape: tuple[int, ...]
    dtype: str = "float32"
    layout: str = ""  # "NHWC" for image inputs and 4-D outputs
    value_range: tuple[float, float] | None = None  # inputs only


@dataclass(frozen=True)
class ModelEntry:
    """One converted network in the manifest."""

    name: str
    file: str
    source: str  # path inside the wheel
    source_file: str  # the original kept beside the conversion, relative to the folder
    source_sha256: str
    onnx_sha256: str
    inputs: tuple[TensorInfo, ...]
    outputs: tuple[TensorInfo, ...]
    summary: str
    origin: str
    licence: str
    verified: str  # how it was checked against the original, or why it was not


@dataclass(frozen=True)
class Manifest:
    """Everything ``manifest.json`` holds."""

    converter: str
    models: tuple[ModelEntry, ...]

    def get(self, name: str) -> ModelEntry | None:
        return next((m for m in self.models if m.name == name), None)

    def to_json(self) -> str:
        data = {
            "format": MANIFEST_FORMAT,
            "converter": self.converter,
            "models": [asdict(m) for m in self.models],
        }
        return json.dumps(data, indent=2) + "\n"

    @staticmethod
    def from_json(text: str) -> Manifest:
        data = json.loads(text)
        if data.get("format") != MANIFEST_FORMAT:
            raise ValueError(f"manifest format {data.get('format')!r}, expected {MANIFEST_FORMAT}")

        def tensor(d: dict) -> TensorInfo:
            vr = d.get("value_range")
            return TensorInfo(
                d["name"],
                tuple(d["shape"]),
                d.get("dtype", "float32"),
                d.get("layout", ""),
                tuple(vr) if vr is not None else None,
            )

        models = tuple(
            ModelEntry(
                **{
                    **m,
                    "inputs": tuple(tensor(t) for t in m["inputs"]),
                    "outputs": tuple(tensor(t) for t in m["outputs"]),
                }
            )
            for m in data["models"]
        )
        return Manifest(str(data["converter"]), models)


def default_models_dir() -> Path:
    """``$MONOCAP_MODELS`` or the per-user cache folder."""
    env = os.environ.get("MONOCAP_MODELS")
    if env:
        return Path(env).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "monocap" / "models"


def resolve_models_dir(models_dir: Path | str | None) -> Path:
    return Path(models_dir).expanduser() if models_dir else default_models_dir()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and a rename (readers never see half)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp makes 0600: a models folder shared between users must stay readable.
        os.chmod(tmp, 0o644)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def read_manifest(models_dir: Path | str | None = None) -> Manifest | None:
    """The folder's manifest, None when there is none; BadModelFile when it is unreadable."""
    path = resolve_models_dir(models_dir) / MANIFEST
    if not path.is_file():
        return None
    try:
        return Manifest.from_json(path.read_text(encoding="utf-8"))
    except (ValueError, KeyError, TypeError) as err:
        raise BadModelFile(f"{path} is corrupt ({err}); rerun `monocap models fetch`") from err


def entry_problem(models_dir: Path, entry: ModelEntry) -> str | None:
    """Why a manifest entry's file is unusable (missing, checksum), or None when it is fine."""
    path = models_dir / entry.file
    if not path.is_file():
        return f"{path} is missing"
    if sha256_file(path) != entry.onnx_sha256:
        return f"{path} does not match its checksum (corrupt or truncated)"
    return None


def model_entry(name: str, models_dir: Path | str | None = None) -> tuple[Path, ModelEntry]:
    """The folder and manifest entry of ``name``; ModelsMissing naming the fetch when absent."""
    folder = resolve_models_dir(models_dir)
    manifest = read_manifest(folder)
    if manifest is None:
        raise ModelsMissing(f"no models in {folder}; {FETCH_HINT}")
    entry = manifest.get(name)
    if entry is None:
        known = ", ".join(m.name for m in manifest.models) or "none"
        if name not in BY_NAME:
            raise ModelsMissing(f"unknown model {name!r} (in {folder}: {known})")
        raise ModelsMissing(f"model {name} is not in {folder}; {FETCH_HINT}")
    return folder, entry


def open_model(
    name: str, models_dir: Path | str | None = None, config: RuntimeConfig | None = None
) -> OnnxModel:
    """A ready :class:`OnnxModel` for a default network, e.g. ``open_model("pose_landmark_full")``.

    Raises ModelsMissing (naming ``monocap models fetch``) when the folder or the model is
    absent, BadModelFile when the file fails its checksum.
    """
    folder, entry = model_entry(name, models_dir)
    problem = entry_problem(folder, entry)
    if problem is not None:
        if "missing" in problem:
            raise ModelsMissing(f"{problem}; {FETCH_HINT}")
        raise BadModelFile(f"{problem}; rerun `monocap models fetch --force`")
    layout = entry.inputs[0].layout if entry.inputs else "NHWC"
    return OnnxModel(folder / entry.file, name=name, config=config, input_layout=layout or "NHWC")
