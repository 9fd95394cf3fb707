"""The shipped lifter network behind one onnxruntime session (format: docs/lifter.md)."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from monocap.errors import BadModelFile
from monocap.lift import normalise as nz

log = logging.getLogger(__name__)

FORMAT = "monocap-lifter-1"
INPUTS = ("window", "log_scale")
OUTPUTS = ("directions", "confidence", "keypoints")


def default_path() -> Path:
    """The network shipped in the package: ``monocap/data/lifter.onnx``."""
    return Path(str(resources.files("monocap") / "data" / "lifter.onnx"))


@dataclass(frozen=True)
class Lifted:
    """The lifter's answer for one frame, camera axes (x right, y down, z forward).

    ``directions (P, 3) float64`` unit vectors parent -> child of :data:`normalise.PARTS`;
    ``confidence (P,) float64`` in [0, 1]; ``keypoints (K, 3) float64`` metres, relative to
    the midpoint of the hips (:data:`normalise.KEYPOINT_NAMES`).
    """

    directions: np.ndarray
    confidence: np.ndarray
    keypoints: np.ndarray


class Lifter:
    """Loads ``lifter.onnx`` and lifts windows of 2D detections to 3D (one CPU thread)."""

    def __init__(self, path: Path | None = None, threads: int = 1) -> None:
        import onnxruntime as ort
        from onnxruntime.capi import onnxruntime_pybind11_state as ort_state

        # onnxruntime's load errors are not all RuntimeErrors (InvalidProtobuf is not).
        load_errors = (
            RuntimeError,
            ValueError,
            OSError,
            ort_state.Fail,
            ort_state.InvalidGraph,
            ort_state.InvalidProtobuf,
            ort_state.NoSuchFile,
        )

        self.path = default_path() if path is None else Path(path)
        if not self.path.is_file():
            raise BadModelFile(f"lifter network not found: {self.path}")
        opts = ort.SessionOptions()
        opts.log_severity_level = 3
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(
                str(self.path), opts, providers=["CPUExecutionProvider"]
            )
        except load_errors as err:
            raise BadModelFile(f"cannot load the lifter network {self.path}: {err}") from err
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get("format") != FORMAT:
            raise BadModelFile(f"{self.path}: not a {FORMAT} network (metadata {meta})")
        names = tuple(i.name for i in self.session.get_inputs())
        outs = tuple(o.name for o in self.session.get_outputs())
        if names != INPUTS or outs != OUTPUTS:
            raise BadModelFile(f"{self.path}: inputs {names} / outputs {outs} are not {FORMAT}")
        shape = self.session.get_inputs()[0].shape
        self.window = int(shape[1])
        if shape[2:] != [nz.N_KEYPOINTS, 3] or self.window % 2 == 0:
            raise BadModelFile(f"{self.path}: input shape {shape} is not (N, T, 24, 3), T odd")
        self.provenance = json.loads(meta.get("provenance", "{}"))

    @property
    def offsets(self) -> np.ndarray:
        """Frame offsets ``(T,)`` of the window around the frame lifted."""
        return nz.window_offsets(self.window)

    def run(self, window: np.ndarray, log_scale: np.ndarray) -> dict[str, np.ndarray]:
        """The raw network: ``window (N, T, K, 3)``, ``log_scale (N, 1)`` -> outputs by name,
        in the virtual camera (``directions (N, P, 3)``, ``confidence (N, P)``,
        ``keypoints (N, K, 3)``)."""
        feed = {
            "window": np.ascontiguousarray(window, np.float32),
            "log_scale": np.ascontiguousarray(log_scale, np.float32),
        }
        return dict(zip(OUTPUTS, self.session.run(list(OUTPUTS), feed), strict=True))

    def lift(
        self, uv: np.ndarray, conf: np.ndarray, intrinsics: tuple[float, float, float, float]
    ) -> Lifted | None:
        """Lift a window ``uv (T, K, 2)`` pixels, ``conf (T, K)`` around its centre frame;
        None when the window has too few keypoints to box the person."""
        uv = np.asarray(uv, np.float64)
        if uv.shape != (self.window, nz.N_KEYPOINTS, 2):
            raise ValueError(f"expected a ({self.window}, {nz.N_KEYPOINTS}, 2) window")
        window, log_scale, rot, ok = nz.normalise(
            uv[None], np.asarray(conf)[None], np.asarray(intrinsics, np.float64)
        )
        if not ok[0]:
            return None
        out = self.run(window, log_scale)
        dirs = nz.unit(nz.to_camera(rot, out["directions"].astype(np.float64)))[0]
        kps = nz.to_camera(rot, out["keypoints"].astype(np.float64))[0]
        conf_p = np.clip(out["confidence"][0].astype(np.float64), 0.0, 1.0)
        return Lifted(dirs, conf_p, kps)
