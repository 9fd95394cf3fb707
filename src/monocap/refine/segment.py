"""Person masks from MediaPipe's ``selfie_segmentation`` network (converted by monocap).

The texture refine carries from frame to frame must come from the person, never from the
background behind a mesh that sits a little off: texels and tracked vertices whose image
pixel the network does not call "person" are dropped.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from monocap.nets.onnx_model import OnnxModel, RuntimeConfig
from monocap.nets.store import open_model

NETWORK = "selfie_segmentation"


class PersonSegmenter:
    """``mask(crop) -> (H, W) float32`` person probability in [0, 1] for a BGR crop.

    The network takes 256 x 256 RGB in [0, 1], the crop stretched (no letterbox), as
    MediaPipe feeds it; the probability is resized back to the crop.
    """

    def __init__(self, models_dir: Path | str | None = None, threads: int = 1) -> None:
        self.net: OnnxModel = open_model(NETWORK, models_dir, RuntimeConfig(threads=threads))
        shape = self.net.input_shape
        self.size = (int(shape[2]), int(shape[1]))  # (W, H)

    def mask(self, crop: np.ndarray) -> np.ndarray:
        h, w = crop.shape[:2]
        x = cv2.resize(crop, self.size, interpolation=cv2.INTER_AREA)
        x = cv2.cvtColor(x, cv2.COLOR_BGR2RGB).astype(np.float32)[None] / 255.0
        out = next(iter(self.net.infer(x).values()))[0, :, :, 0]
        return cv2.resize(np.clip(out, 0.0, 1.0), (w, h), interpolation=cv2.INTER_LINEAR)
