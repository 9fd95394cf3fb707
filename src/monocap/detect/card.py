"""Plug-in networks of the paper's kind: a crop in, S and L maps out, described by a card.

``--body-net NET.onnx --body-card CARD.json`` (and ``--hand-*``) run such a network on the
body (hand) crop the tracker found; its maps replace the default ones and the measurements
are extracted from them as the paper does (:func:`monocap.pof.extract_keypoints`,
:func:`monocap.pof.extract_pofs`). A card is JSON::

    {"input": "image", "input_size": 368, "layout": "NCHW", "color": "BGR",
     "mean": [128, 128, 128], "std": [256, 256, 256],
     "S": {"output": "heatmaps", "channels": [0, 1, ...]},
     "L": {"output": "pofs", "channels": [0, 1, 2, ...]},
     "output_layout": "NCHW"}

The tensor is ``(pixel - mean) / std`` with pixels 0..255 in ``color`` order; ``channels``
pick, in our order (skeleton.BODY_KEYPOINTS / BODY_PARTS x (x, y, z), or the hand's), the
output channels; outputs of any size are resampled to 46 x 46 over the crop. A hand network
is taken to be a left-hand one: the right hand is mirrored before it and its maps are
mirrored back (x of L negated).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monocap import pof
from monocap.detect.geometry import Roi, apply_affine, crop_image
from monocap.detect.measure import MAP_SIZE, map_to_image, resample_maps
from monocap.detect.networks import Model
from monocap.errors import BadModelFile, UsageError
from monocap.io.paths import existing


@dataclass(frozen=True)
class NetworkCard:
    """A parsed card (see the module docstring)."""

    input: str
    input_size: int
    layout: str
    color: str
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    s_output: str
    s_channels: tuple[int, ...]
    l_output: str
    l_channels: tuple[int, ...]
    output_layout: str

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.__dict__.items()}

    @staticmethod
    def from_dict(d: dict, keypoints: int, parts: int) -> NetworkCard:
        """Validate a card for a network with ``keypoints`` S and ``3 * parts`` L channels."""
        try:
            card = NetworkCard(
                input=str(d["input"]),
                input_size=int(d.get("input_size", 368)),
                layout=str(d.get("layout", "NCHW")).upper(),
                color=str(d.get("color", "BGR")).upper(),
                mean=tuple(float(v) for v in d.get("mean", (0.0, 0.0, 0.0))),
                std=tuple(float(v) for v in d.get("std", (255.0, 255.0, 255.0))),
                s_output=str(d["S"]["output"]),
                s_channels=tuple(int(c) for c in d["S"]["channels"]),
                l_output=str(d["L"]["output"]),
                l_channels=tuple(int(c) for c in d["L"]["channels"]),
                output_layout=str(d.get("output_layout", "NCHW")).upper(),
            )
        except (KeyError, TypeError, ValueError, OverflowError) as err:
            raise UsageError(f"network card: missing or bad field ({err!r})") from err
        problems = []
        if card.layout not in ("NCHW", "NHWC") or card.output_layout not in ("NCHW", "NHWC"):
            problems.append("layout and output_layout must be NCHW or NHWC")
        if card.color not in ("BGR", "RGB"):
            problems.append("color must be BGR or RGB")
        if len(card.mean) != 3 or len(card.std) != 3 or min(card.std) <= 0:
            problems.append("mean and std need 3 values, std positive")
        if len(card.s_channels) != keypoints:
            problems.append(f"S needs {keypoints} channels, not {len(card.s_channels)}")
        if len(card.l_channels) != 3 * parts:
            problems.append(f"L needs {3 * parts} channels, not {len(card.l_channels)}")
        if not MIN_INPUT_SIZE <= card.input_size <= MAX_INPUT_SIZE:
            problems.append(f"input_size must be {MIN_INPUT_SIZE} to {MAX_INPUT_SIZE} pixels")
        if min(card.s_channels + card.l_channels, default=0) < 0:
            problems.append("channel indices must be >= 0")
        if not all(np.isfinite(card.mean + card.std)):
            problems.append("mean and std must be finite")
        if problems:
            raise UsageError("network card: " + "; ".join(problems))
        return card

    @staticmethod
    def load(path: Path, keypoints: int, parts: int) -> NetworkCard:
        path = existing(path, "network card")
        try:
            d = json.loads(Path(path).read_text())
        except (OSError, ValueError, RecursionError) as err:
            raise UsageError(f"cannot read network card {path}: {err}") from err
        if not isinstance(d, dict):
            raise UsageError(f"network card {path} must be a JSON object")
        return NetworkCard.from_dict(d, keypoints, parts)

    def check_model(self, inputs, outputs, where: str) -> None:
        """UsageError unless the network's real ``inputs``/``outputs`` (TensorSpec tuples of
        an OnnxModel: name, shape with None for open axes) are what this card says."""
        problems = []
        by_name = {t.name: t for t in inputs}
        if len(inputs) != 1 or self.input not in by_name:
            problems.append(
                f"the card's input {self.input!r}, the network's {sorted(by_name)} (needs one)"
            )
        else:
            shape = by_name[self.input].shape
            n = self.input_size
            want = (1, 3, n, n) if self.layout == "NCHW" else (1, n, n, 3)
            if len(shape) != 4 or any(
                d is not None and d != w for d, w in zip(shape, want, strict=False)
            ):
                problems.append(f"input {self.input!r} has shape {shape}, the card means {want}")
        outs = {t.name: t for t in outputs}
        for label, name, chans in (
            ("S", self.s_output, self.s_channels),
            ("L", self.l_output, self.l_channels),
        ):
            if name not in outs:
                problems.append(f"{label} output {name!r} is not one of {sorted(outs)}")
                continue
            shape = outs[name].shape
            if len(shape) not in (3, 4):
                problems.append(f"{label} output {name!r} has shape {shape}, not maps")
                continue
            axis = (1 if len(shape) == 4 else 0) if self.output_layout == "NCHW" else -1
            have = shape[axis]
            if have is not None and max(chans) >= have:
                problems.append(
                    f"{label} asks for channel {max(chans)} of {name!r}, which has {have}"
                )
        if problems:
            raise UsageError(f"network card does not fit {where}: " + "; ".join(problems))


# Crop sizes a plug-in network may ask for: smaller is no image, larger no crop of a person.
MIN_INPUT_SIZE, MAX_INPUT_SIZE = 8, 4096


def card_input(crop_bgr: np.ndarray, card: NetworkCard) -> np.ndarray:
    """``(N, N, 3) uint8`` BGR crop -> the network's ``(1, ...)`` float32 input."""
    img = crop_bgr if card.color == "BGR" else cv2.cvtColor(crop_bgr, cv2.COLOR_BGR2RGB)
    x = (img.astype(np.float32) - np.array(card.mean, np.float32)) / np.array(card.std, np.float32)
    x = x.transpose(2, 0, 1) if card.layout == "NCHW" else x
    return np.ascontiguousarray(x[None])


def _channels(out: np.ndarray, layout: str, pick: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(out, np.float32)
    a = a[0] if a.ndim == 4 else a
    if a.ndim != 3:
        raise BadModelFile(f"the network gave an output of shape {np.shape(out)}, not maps")
    if layout == "NHWC":
        a = a.transpose(2, 0, 1)
    if max(pick) >= a.shape[0]:
        raise BadModelFile(
            f"the card asks for channel {max(pick)} of an output with {a.shape[0]} channels"
        )
    return a[list(pick)]


def maps_from_outputs(
    outputs: dict[str, np.ndarray], card: NetworkCard
) -> tuple[np.ndarray, np.ndarray]:
    """The card's S ``(K, 46, 46)`` and L ``(3P, 46, 46)`` from the network's outputs."""
    s = _channels(outputs[card.s_output], card.output_layout, card.s_channels)
    l_maps = _channels(outputs[card.l_output], card.output_layout, card.l_channels)
    if s.shape[1:] != (MAP_SIZE, MAP_SIZE):
        s = resample_maps(s)
    if l_maps.shape[1:] != (MAP_SIZE, MAP_SIZE):
        l_maps = resample_maps(l_maps)
    return s, l_maps


def unmirror(s: np.ndarray, l_maps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Maps of a mirrored crop -> maps of the unmirrored crop (x of every L vector negated)."""
    s = s[:, :, ::-1].copy()
    l_maps = l_maps[:, :, ::-1].copy()
    l_maps[0::3] *= -1.0
    return s, l_maps


@dataclass(frozen=True)
class MapMeasurement:
    """What a plug-in network gave: maps over the crop and the measurements from them.

    S ``(K, 46, 46)``, L ``(3P, 46, 46)`` float32; map_to_image ``(2, 3)``; xy ``(K, 2)`` image
    pixels (NaN where S is empty); conf ``(K,)``; direction ``(P, 3)``; dir_conf ``(P,)``.
    """

    S: np.ndarray
    L: np.ndarray
    map_to_image: np.ndarray
    xy: np.ndarray
    conf: np.ndarray
    direction: np.ndarray
    dir_conf: np.ndarray


def run_card_network(
    model: Model,
    card: NetworkCard,
    image: np.ndarray,
    roi: Roi,
    parts: np.ndarray,
    flip: bool = False,
) -> MapMeasurement:
    """Run a plug-in network on the ``roi`` crop of ``image`` and measure from its maps."""
    crop, _ = crop_image(image, roi, card.input_size, card.input_size, flip=flip)
    outputs = model.infer({card.input: card_input(crop, card)})
    s, l_maps = maps_from_outputs(outputs, card)
    if flip:
        s, l_maps = unmirror(s, l_maps)
    affine = map_to_image(roi)
    kp = pof.extract_keypoints(s)
    ori = pof.extract_pofs(l_maps, kp.xy, parts)
    xy = apply_affine(affine, kp.xy).astype(np.float32)
    # Only parts whose joints were both found get an orientation confidence.
    conf_joint = np.minimum(kp.confidence[parts[:, 0]], kp.confidence[parts[:, 1]])
    return MapMeasurement(
        s,
        l_maps,
        affine,
        xy,
        kp.confidence,
        ori.dirs,
        (ori.conf * (conf_joint > 0)).astype(np.float32),
    )
