"""The networks detect runs, behind one small interface, and the default set from the store.

Anything with ``infer(inputs: dict[str, ndarray]) -> dict[str, ndarray]`` is a :class:`Model`
(``monocap.nets.store.OnnxModel`` in the shipped path; tests may wrap other runtimes). The
default networks are MediaPipe's, converted to ONNX by ``monocap models``; they keep the
TFLite input and output names and NHWC layout, which is what the names below refer to.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from monocap.errors import BadModelFile

log = logging.getLogger(__name__)

# Store names of the default networks (one file each under the models directory).
DEFAULT_MODELS: dict[str, str] = {
    "pose_detector": "pose_detection",
    "pose_landmarks": "pose_landmark_full",
    "hand_recrop": "hand_recrop",
    "hand_landmarks": "hand_landmark_full",
    "face_landmarks": "face_landmark",
}
INPUT_NAME = "input_1"
# Output names in the order the decoders take them (TFLite names, kept by the converter).
OUTPUTS: dict[str, tuple[str, ...]] = {
    "pose_detector": ("Identity", "Identity_1"),  # raw boxes (1,2254,12), scores (1,2254,1)
    # landmarks, flag, heatmap, world (Identity_2, the segmentation mask, is not used)
    "pose_landmarks": ("Identity", "Identity_1", "Identity_3", "Identity_4"),
    "hand_recrop": ("output_crop",),  # (1,1,1,4)
    # landmarks, presence, handedness, world
    "hand_landmarks": ("Identity", "Identity_1", "Identity_2", "Identity_3"),
    "face_landmarks": ("conv2d_21", "conv2d_31"),  # mesh (1,1,1,1404), flag logit (1,1,1,1)
}


class Model(Protocol):
    """A network: named input arrays in, named output arrays out."""

    def infer(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]: ...


def run(model: Model, role: str, tensor: np.ndarray) -> list[np.ndarray]:
    """Run a default network on one ``(1, H, W, 3)`` tensor; outputs in decoder order.

    Falls back to the outputs' own order when a runtime renamed them (same count needed).
    """
    out = model.infer({INPUT_NAME: tensor})
    names = OUTPUTS[role]
    if all(n in out for n in names):
        return [out[n] for n in names]
    values = list(out.values())
    if role == "pose_landmarks" and len(values) == 5:
        return [values[0], values[1], values[3], values[4]]  # skip the segmentation mask
    if len(values) != len(names):
        raise BadModelFile(f"{role}: expected outputs {names}, got {sorted(out)}")
    return values


@dataclass(frozen=True)
class DefaultNetworks:
    """The five default networks, by role."""

    pose_detector: Model
    pose_landmarks: Model
    hand_recrop: Model
    hand_landmarks: Model
    face_landmarks: Model

    @staticmethod
    def open(models_dir: Path | None = None, parallel: bool = True) -> DefaultNetworks:
        """Open the default networks from the models store (raises ModelsMissing).

        With ``parallel`` every network gets one thread, so that they can run side by side
        (DetectStage runs both hands and the face in a pool, and the next frame's pose
        network beside them) instead of fighting over the cores; without it, onnxruntime's
        default (one thread per core) for each.
        """
        try:
            from monocap.nets.store import open_model  # imported only when detect runs
        except ImportError as err:
            from monocap.errors import ModelsMissing

            raise ModelsMissing(f"the models store is not available ({err})") from err

        from monocap.nets.store import RuntimeConfig

        one = RuntimeConfig(threads=1) if parallel else None
        models = {role: open_model(name, models_dir, one) for role, name in DEFAULT_MODELS.items()}
        return DefaultNetworks(**models)


def default_model_ids(models_dir: Path | None = None) -> dict[str, str]:
    """``{role: "name:sha256[:16]"}`` of the stored default networks, for fingerprints (a
    re-converted network then redoes the frames)."""
    from monocap.nets.store import model_entry

    ids = {}
    for role, name in DEFAULT_MODELS.items():
        _, entry = model_entry(name, models_dir)
        ids[role] = f"{name}:{entry.onnx_sha256[:16]}"
    return ids


def open_plugin_model(path: Path, layout: str = "NCHW") -> Model:
    """A user's plug-in ``.onnx`` network as an OnnxModel (BadModelFile when unreadable)."""
    from onnxruntime.capi import onnxruntime_pybind11_state as ort_state

    from monocap.nets.store import OnnxModel

    # onnxruntime's own load errors (InvalidProtobuf, ...) are not RuntimeErrors.
    load_errors = (
        ort_state.Fail,
        ort_state.InvalidGraph,
        ort_state.InvalidProtobuf,
        ort_state.InvalidArgument,
        ort_state.NoSuchFile,
        ort_state.NotImplemented,
    )
    try:
        return OnnxModel(path, name=Path(path).stem, input_layout=layout)
    except load_errors as err:
        raise BadModelFile(f"cannot load network {path}: {err}") from err
