"""Load a body model by name: the shipped default, Adam from its release files, or a file."""

from __future__ import annotations

from pathlib import Path

from monocap.body.adam import load_adam
from monocap.body.model import BodyModel
from monocap.body.modelfile import read_body_model
from monocap.errors import UsageError


def default_model_path() -> Path:
    """The body model shipped inside the package."""
    return Path(__file__).resolve().parent.parent / "data" / "body_default.npz"


def load_body_model(name: str = "default", model_dir: Path | None = None) -> BodyModel:
    """Load a body model: ``"default"`` (shipped, from Anny), ``"adam"`` (needs model_dir,
    the Monocular Total Capture release files), or a path to a model ``.npz``."""
    if name == "default":
        return read_body_model(default_model_path())
    if name == "adam":
        if model_dir is None:
            raise UsageError("--model adam needs --model-dir DIR with the Adam files")
        return load_adam(Path(model_dir))
    if name.endswith(".npz"):
        return read_body_model(Path(name))
    raise UsageError(f"unknown body model {name!r}: use 'default', 'adam' or a path to an .npz")
