"""``OnnxModel``: one onnxruntime session with typed, named inputs and outputs.

The constructor only opens the session (no downloads, no prints). Providers come from a
:class:`RuntimeConfig`: the CPU by default, CUDA when onnxruntime-gpu is installed and asked
for.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monocap.errors import BadModelFile, UsageError

log = logging.getLogger(__name__)

DEVICES = ("cpu", "cuda", "auto")


@dataclass(frozen=True)
class RuntimeConfig:
    """How to run a network. ``threads`` 0 lets onnxruntime pick (one per core).

    ``spin``: whether onnxruntime's idle pool threads busy-wait for work. Off by default:
    spinning shortens a lone call by a little and burns the cores that other threads (and
    other users of a shared machine) need; with detect's hands and face running beside the
    pose network, spinning cost 30 % more CPU time on a 1080p clip (2 cores).
    """

    device: str = "cpu"  # "cpu", "cuda" (fails without onnxruntime-gpu), "auto"
    threads: int = 0
    inter_threads: int = 1
    spin: bool = False


def providers_for(device: str) -> list[str]:
    """onnxruntime provider list for ``device``; UsageError when CUDA is asked but absent."""
    import onnxruntime as ort

    if device not in DEVICES:
        raise UsageError(f"unknown device {device!r}; use one of {', '.join(DEVICES)}")
    available = ort.get_available_providers()
    has_cuda = "CUDAExecutionProvider" in available
    if device == "cuda" and not has_cuda:
        raise UsageError(
            "device 'cuda' needs onnxruntime-gpu (pip install onnxruntime-gpu); "
            f"this onnxruntime offers {', '.join(available)}"
        )
    if device == "cuda" or (device == "auto" and has_cuda):
        return ["CUDAExecutionProvider", "CPUExecutionProvider"]
    return ["CPUExecutionProvider"]


@dataclass(frozen=True)
class TensorSpec:
    """Name, shape and dtype of one model input or output (shape entries None if dynamic)."""

    name: str
    shape: tuple[int | None, ...]
    dtype: str


ORT_DTYPES = {
    "tensor(float)": "float32",
    "tensor(float16)": "float16",
    "tensor(double)": "float64",
    "tensor(int64)": "int64",
    "tensor(int32)": "int32",
    "tensor(uint8)": "uint8",
    "tensor(int8)": "int8",
    "tensor(bool)": "bool",
}


def _spec(arg: object) -> TensorSpec:
    shape = tuple(d if isinstance(d, int) else None for d in arg.shape)  # type: ignore[attr-defined]
    dtype = ORT_DTYPES.get(arg.type, arg.type)  # type: ignore[attr-defined]
    return TensorSpec(arg.name, shape, dtype)  # type: ignore[attr-defined]


def _for_cuda(source: bytes | str) -> bytes | str:
    """The model without CPU-only FusedConv(Clip) nodes, which CUDA's kernel cannot run."""
    import onnx
    from google.protobuf.message import DecodeError

    from monocap.nets.ort_fusion import unfuse_conv_add_clip

    try:
        proto = onnx.load_from_string(source) if isinstance(source, bytes) else onnx.load(source)
    except (OSError, ValueError, DecodeError) as err:
        raise BadModelFile(
            f"cannot read network {source if isinstance(source, str) else ''}: {err}"
        ) from err
    if not unfuse_conv_add_clip(proto):
        return source
    return proto.SerializeToString()


class OnnxModel:
    """A loaded network. ``infer`` takes one array or a dict and returns outputs by name.

    Attributes: ``name``; ``inputs``/``outputs`` (TensorSpec tuples); for the usual single
    input, ``input_name``, ``input_shape`` (e.g. ``(1, 256, 256, 3)``) and ``input_layout``
    ("NHWC" for every converted MediaPipe network); ``output_names``.
    """

    def __init__(
        self,
        model: Path | str | bytes,
        name: str | None = None,
        config: RuntimeConfig | None = None,
        input_layout: str = "NHWC",
    ) -> None:
        import onnxruntime as ort

        cfg = config or RuntimeConfig()
        opts = ort.SessionOptions()
        opts.log_severity_level = 3  # onnxruntime's warnings are not the user's business
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        if cfg.threads:
            opts.intra_op_num_threads = int(cfg.threads)
        opts.inter_op_num_threads = max(int(cfg.inter_threads), 1)
        spin = "1" if cfg.spin else "0"
        opts.add_session_config_entry("session.intra_op.allow_spinning", spin)
        opts.add_session_config_entry("session.inter_op.allow_spinning", spin)
        source: bytes | str = model if isinstance(model, bytes) else str(model)
        self.name = name or (Path(model).stem if not isinstance(model, bytes) else "model")
        providers = providers_for(cfg.device)
        if "CUDAExecutionProvider" in providers:
            source = _for_cuda(source)
        try:
            self.session = ort.InferenceSession(source, opts, providers=providers)
        except (RuntimeError, ValueError, OSError) as err:
            # onnxruntime raises its own Fail/InvalidProtobuf (RuntimeError subclasses).
            raise BadModelFile(f"cannot load network {self.name}: {err}") from err
        self.inputs = tuple(_spec(a) for a in self.session.get_inputs())
        self.outputs = tuple(_spec(a) for a in self.session.get_outputs())
        self.output_names = tuple(o.name for o in self.outputs)
        self.input_name = self.inputs[0].name
        self.input_shape = self.inputs[0].shape
        self.input_layout = input_layout
        self.providers = tuple(self.session.get_providers())
        log.debug("opened %s on %s", self.name, ", ".join(self.providers))

    def _feed(self, inputs: dict[str, np.ndarray] | np.ndarray) -> dict[str, np.ndarray]:
        if not isinstance(inputs, dict):
            if len(self.inputs) != 1:
                raise ValueError(f"{self.name} has {len(self.inputs)} inputs; pass a dict")
            inputs = {self.input_name: inputs}
        feed = {}
        for spec in self.inputs:
            if spec.name not in inputs:
                raise ValueError(f"{self.name}: missing input {spec.name!r}")
            arr = np.asarray(inputs[spec.name], dtype=spec.dtype)
            if arr.ndim == len(spec.shape) - 1 and spec.shape[0] == 1:
                arr = arr[None]  # a single image without its batch axis
            if arr.ndim != len(spec.shape) or any(
                want is not None and want != got
                for want, got in zip(spec.shape, arr.shape, strict=True)
            ):
                raise ValueError(
                    f"{self.name}: input {spec.name!r} wants shape {spec.shape}, got {arr.shape}"
                )
            feed[spec.name] = np.ascontiguousarray(arr)
        unknown = set(inputs) - set(feed)
        if unknown:
            raise ValueError(f"{self.name}: unknown inputs {sorted(unknown)}")
        return feed

    def infer(self, inputs: dict[str, np.ndarray] | np.ndarray) -> dict[str, np.ndarray]:
        """Run once. ``inputs``: ``{name: array}`` or the one input's array (float32 cast).

        Returns ``{output name: array}`` in the model's output order.
        """
        values = self.session.run(list(self.output_names), self._feed(inputs))
        return dict(zip(self.output_names, values, strict=True))

    def __repr__(self) -> str:
        return f"OnnxModel({self.name!r}, input={self.input_name}{self.input_shape})"
