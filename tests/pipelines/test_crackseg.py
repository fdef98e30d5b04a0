"""The crack-mask detector's tiling and grouping, on a hand-made per-pixel ONNX model whose answer is
known everywhere: probability = 1 - the pixel's mean brightness (dark pixels are cracks)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.detect.crackseg import _starts, crack_probability
from iiw.pipelines.detect.onnx_model import ModelError, load_model, use_model_folders
from iiw.pipelines.errors import ParameterError

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402


@pytest.fixture(autouse=True)
def _models_in_tmp_path(tmp_path):
    """The models these tests build are named from tmp_path, as a user's IIW_MODELS_DIR would hold them."""
    use_model_folders(tmp_path)
    yield
    use_model_folders()


def _darkness_model(
    path: Path, input_hw: tuple = ("height", "width"), output_channels: int = 1, metadata: dict | None = None
) -> Path:
    image = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, *input_hw])
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, output_channels, *input_hw])
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], axes=[1], keepdims=1),
        helper.make_node("Sub", ["one", "mean"], ["dark"]),
    ]
    if output_channels > 1:
        nodes.append(helper.make_node("Concat", ["dark"] * output_channels, ["output0"], axis=1))
    else:
        nodes[-1].output[0] = "output0"
    graph = helper.make_graph(
        nodes, "darkness", [image], [out], [numpy_helper.from_array(np.array(1.0, np.float32), "one")]
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def test_tiles_cover_the_image_and_overlap():
    assert _starts(100, 512) == [0]
    starts = _starts(700, 128)
    assert starts[0] == 0 and starts[-1] == 700 - 128
    assert all(
        b - a <= 128 - 32 for a, b in zip(starts, starts[1:], strict=False)
    )  # consecutive tiles overlap >= 32 px


def test_tiled_probability_equals_the_per_pixel_answer(tmp_path):
    model = load_model(_darkness_model(tmp_path / "dark.onnx"), threads=1)
    rng = np.random.default_rng(3)
    image = rng.integers(0, 256, (301, 707, 3), dtype=np.uint8)  # sides not multiples of 8 or of the tile
    expected = 1.0 - image.astype(np.float32).mean(axis=2) / 255.0
    for tile in (128, 512, 1024):
        np.testing.assert_allclose(crack_probability(model, image, tile_px=tile), expected, atol=1e-5)


def test_tiles_follow_the_models_stride(tmp_path):
    starts = _starts(700, 200, 16)
    assert all(start % 16 == 0 for start in starts[:-1]) and starts[-1] == 700 - 200
    model = load_model(_darkness_model(tmp_path / "dark16.onnx", metadata={"stride": "16"}), threads=1)
    image = np.random.default_rng(4).integers(0, 256, (97, 203, 3), dtype=np.uint8)
    expected = 1.0 - image.astype(np.float32).mean(axis=2) / 255.0
    np.testing.assert_allclose(crack_probability(model, image, tile_px=100), expected, atol=1e-5)
    odd = load_model(_darkness_model(tmp_path / "odd.onnx", metadata={"stride": "eight"}), threads=1)
    with pytest.raises(ModelError, match="metadata 'stride' must be a whole number"):
        crack_probability(odd, image, tile_px=128)


def test_a_dark_line_becomes_one_crack_with_its_length_and_width(tmp_path):
    model = _darkness_model(tmp_path / "dark.onnx")
    image = np.full((240, 400, 3), 220, dtype=np.uint8)
    image[100:103, 50:250] = 20  # a crack 200 px long, 3 px wide
    image[10:13, 10:14] = 20  # a speck of 12 px, below min_area_px
    output = registry.get("detector", "crackseg").run(
        image, {"model": model.name, "threshold": 0.5, "min_area_px": 20, "tile_px": 128}
    )
    detections = output.detections
    assert len(detections) == 1 and output.rivets == ()
    crack = detections[0]
    assert crack.kind == "crack" and crack.bbox == (50, 100, 250, 103)
    assert crack.mask.all() and crack.confidence == pytest.approx(1 - 20 / 255, abs=1e-5)


def test_incompatible_models_get_one_clear_error(tmp_path):
    image = np.zeros((64, 64, 3), dtype=np.uint8)
    crackseg = registry.get("detector", "crackseg")
    fixed = _darkness_model(tmp_path / "fixed.onnx", input_hw=(64, 64))
    with pytest.raises(ModelError, match="must take any size"):
        crackseg.run(image, {"model": fixed.name})
    two = _darkness_model(tmp_path / "two.onnx", output_channels=2)
    with pytest.raises(ModelError, match=r"output shape \(1, 2, 64, 64\)"):
        crackseg.run(image, {"model": two.name})
    with pytest.raises(ParameterError, match="no model named 'absent.onnx'"):
        crackseg.run(image, {"model": "absent.onnx"})
