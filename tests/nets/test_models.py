"""The converted default networks against their TFLite originals, from the models folder.

Needs the folder ``make install`` fills (``$MONOCAP_MODELS`` or ~/.cache/monocap/models);
the test is skipped, saying so, when it is absent. The folder keeps each original under
``source/``, so no wheel is needed here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monocap.errors import BadModelFile
from monocap.nets import catalog
from monocap.nets.reference import (
    check_model,
    image_input,
    litert_available,
    merge,
    random_inputs,
)
from monocap.nets.store import (
    OnnxModel,
    entry_problem,
    open_model,
    read_manifest,
    resolve_models_dir,
    sha256_file,
)

FOLDER = resolve_models_dir(None)


def _manifest():
    try:
        return read_manifest(FOLDER)
    except BadModelFile:
        return None  # reported as a skip below; `monocap models fetch` repairs it


MANIFEST = _manifest()
pytestmark = pytest.mark.skipif(
    MANIFEST is None,
    reason=f"no readable models in {FOLDER}: run `make install` (monocap models fetch)",
)
NAMES = [m.name for m in catalog.MODELS]


@pytest.fixture(scope="module")
def astronaut() -> np.ndarray:
    skimage_data = pytest.importorskip("skimage.data")
    return skimage_data.astronaut()  # (512, 512, 3) uint8 RGB, a real photo of a person


def _paths(name: str) -> tuple[Path, Path]:
    entry = MANIFEST.get(name)
    assert entry is not None, f"{name} missing from the manifest"
    return FOLDER / entry.file, FOLDER / entry.source_file


@pytest.mark.parametrize("name", NAMES)
def test_manifest_entry_is_intact_and_pinned(name):
    entry = MANIFEST.get(name)
    spec = catalog.BY_NAME[name]
    assert entry_problem(FOLDER, entry) is None
    assert entry.source_sha256 == spec.sha256
    assert sha256_file(FOLDER / entry.source_file) == spec.sha256
    assert entry.licence == "Apache-2.0"
    assert entry.inputs[0].layout == "NHWC"
    assert tuple(entry.inputs[0].value_range) == spec.input_range


@pytest.mark.skipif(not litert_available(), reason="ai-edge-litert (dev extra) not installed")
@pytest.mark.parametrize("name", NAMES)
def test_matches_litert_on_random_and_photo(name, astronaut):
    onnx_path, tflite_path = _paths(name)
    spec = catalog.BY_NAME[name]
    model = open_model(name)
    shape = model.input_shape
    inputs = random_inputs(shape, spec.input_range, count=2, seed=7)
    inputs.append(image_input(astronaut, shape, spec.input_range))
    report = check_model(name, tflite_path.read_bytes(), onnx_path.read_bytes(), inputs)
    assert report.ok, report.summary()
    # The photo alone, too: a real image must not hide behind the random inputs' scale.
    photo = check_model(name, tflite_path.read_bytes(), onnx_path.read_bytes(), inputs[-1:])
    assert photo.ok, photo.summary()
    assert merge([report.outputs, photo.outputs])


def test_open_model_interface():
    model = open_model("pose_landmark_full")
    assert isinstance(model, OnnxModel)
    assert model.input_name == "input_1"
    assert model.input_shape == (1, 256, 256, 3)
    assert model.input_layout == "NHWC"
    assert model.output_names == (
        "Identity",
        "Identity_1",
        "Identity_2",
        "Identity_3",
        "Identity_4",
    )
    x = np.zeros((256, 256, 3), np.float32)  # a single image without its batch axis
    out = model.infer(x)
    assert out["Identity"].shape == (1, 195)
    assert out["Identity_2"].shape == (1, 256, 256, 1)
    assert out["Identity_3"].shape == (1, 64, 64, 39)
    assert out["Identity_4"].shape == (1, 117)
    with pytest.raises(ValueError, match="wants shape"):
        model.infer(np.zeros((1, 128, 128, 3), np.float32))


def test_photo_gives_a_confident_pose(astronaut):
    # The astronaut fills the frame: the pose flag (Identity_1, a probability) must be high and
    # the nose (landmark 0) inside the upper half of the crop.
    model = open_model("pose_landmark_full")
    out = model.infer(image_input(astronaut, model.input_shape, (0.0, 1.0)))
    assert float(out["Identity_1"][0, 0]) > 0.5
    nose = out["Identity"].reshape(39, 5)[0]
    assert 0 < nose[0] < 256 and 0 < nose[1] < 128


def test_cuda_variant_drops_cpu_only_fusions_and_agrees():
    import onnx

    from monocap.nets.onnx_model import _for_cuda

    path, _ = _paths("pose_landmark_full")
    plain = _for_cuda(str(path))
    assert isinstance(plain, bytes)
    assert not any(n.op_type == "FusedConv" for n in onnx.load_from_string(plain).graph.node)
    x = random_inputs((1, 256, 256, 3), (0.0, 1.0), count=1, seed=3)[0]
    a, b = OnnxModel(path).infer(x), OnnxModel(plain).infer(x)
    for name in a:
        np.testing.assert_allclose(b[name], a[name], atol=1e-3 + 1e-4 * np.abs(a[name]).max())
