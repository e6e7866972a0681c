"""Backbones: OnnxBackbone on ONNX models built here (a graph of known
output, checked value by value against NumPy, and a small ViT checked
against its NumPy forward pass), its errors, and HandcraftedBackbone."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import travrs
from travrs.backbones import IMAGENET_MEAN, IMAGENET_STD, grid_shape

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
import onnx_models as om  # noqa: E402  (tests/onnx_models.py)


def normalise(img: np.ndarray) -> np.ndarray:
    return (img.astype(np.float64) / 255.0 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD)


def patch_means(x: np.ndarray, p: int) -> np.ndarray:
    H, W, C = x.shape
    return x.reshape(H // p, p, W // p, p, C).mean(axis=(1, 3))


@pytest.fixture
def image(rng):
    return rng.integers(0, 256, (48, 80, 3), dtype=np.uint8)  # 3 x 5 patches of 16


def test_grid_shape_rounds_to_nearest():
    assert grid_shape(480, 640, 16) == (30, 40)
    assert grid_shape(360, 480, 16) == (23, 30)  # 22.5 rounds up
    assert grid_shape(544, 1024, 16) == (34, 64)
    assert grid_shape(20, 16, 16) == (1, 1)
    with pytest.raises(ValueError, match="at least one patch"):
        grid_shape(15, 64, 16)
    with pytest.raises(TypeError, match="patch_size"):  # 1.5 was truncated to 1
        grid_shape(100, 100, 1.5)
    with pytest.raises(ValueError, match="patch_size"):
        grid_shape(100, 100, 0)


def test_token_layout_and_preprocessing_value_by_value(tmp_path, image):
    prefix = np.array([[9.0, 9.0, 9.0], [7.0, 7.0, 7.0], [5.0, 5.0, 5.0]], np.float32)  # CLS + 2 registers
    path = om.patch_mean_model(tmp_path / "m.onnx", prefix=prefix)
    want = patch_means(normalise(image), 16)
    for n_prefix in (None, 3):  # inferred from N - h*w, or given
        b = travrs.OnnxBackbone(path, num_prefix_tokens=n_prefix)
        f = b(image)
        assert f.shape == (3, 5, 3) and f.dtype == np.float32 and f.flags.c_contiguous
        np.testing.assert_allclose(f, want, atol=1e-5)


def test_grid_output_is_transposed(tmp_path, image):
    b = travrs.OnnxBackbone(om.patch_mean_model(tmp_path / "g.onnx", grid_output=True))
    np.testing.assert_allclose(b(image), patch_means(normalise(image), 16), atol=1e-5)


def test_resize_keeps_aspect_to_patch_multiples(tmp_path, rng):
    b = travrs.OnnxBackbone(om.patch_mean_model(tmp_path / "m.onnx", prefix=np.zeros((1, 3), np.float32)))
    small = rng.integers(0, 256, (50, 70, 3), dtype=np.uint8)  # -> 48 x 64 (shrink: INTER_AREA)
    x = b.preprocess(small)
    assert x.shape == (1, 3, 48, 64)
    ref = normalise(cv2.resize(small, (64, 48), interpolation=cv2.INTER_AREA))
    np.testing.assert_allclose(x[0].transpose(1, 2, 0), ref, atol=1e-5)
    np.testing.assert_allclose(b(small), patch_means(ref, 16), atol=1e-5)
    grow = rng.integers(0, 256, (40, 40, 3), dtype=np.uint8)  # 2.5 patches -> 48 x 48 (INTER_LINEAR)
    ref = normalise(cv2.resize(grow, (48, 48), interpolation=cv2.INTER_LINEAR))
    np.testing.assert_allclose(b.preprocess(grow)[0].transpose(1, 2, 0), ref, atol=1e-5)
    exact = rng.integers(0, 256, (32, 48, 3), dtype=np.uint8)  # no resize at all
    np.testing.assert_allclose(b.preprocess(exact)[0].transpose(1, 2, 0), normalise(exact), atol=1e-6)


@pytest.mark.parametrize("registers", [0, 4])
def test_small_vit_matches_numpy_forward(tmp_path, rng, registers):
    path = om.vit_model(tmp_path / "vit.onnx", registers=registers)
    img = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    b = travrs.OnnxBackbone(path)
    f = b(img)
    x = normalise(img).transpose(2, 0, 1)[None]
    tokens = om.vit_forward(x, registers=registers)
    assert f.shape == (4, 6, 32)
    np.testing.assert_allclose(f, tokens[0, 1 + registers :].reshape(4, 6, 32), atol=2e-4)
    # another size through the same (dynamic) model
    assert b(rng.integers(0, 256, (48, 48, 3), dtype=np.uint8)).shape == (3, 3, 32)


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.onnx"):
        travrs.OnnxBackbone(tmp_path / "nothere.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_text("this is not a model")
    with pytest.raises(ValueError, match="junk.onnx: not an ONNX model"):
        travrs.OnnxBackbone(junk)


def test_shapes_that_do_not_fit(tmp_path, rng, image):
    from onnx import TensorProto, helper

    # a model whose input is not an image batch
    g = helper.make_graph(
        [helper.make_node("Identity", ["x"], ["y"])],
        "flat",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 10])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 10])],
    )
    flat = om._save(g, tmp_path / "flat.onnx")
    with pytest.raises(ValueError, match=r"flat.onnx: input 'x' must be an image batch \(1, 3, H, W\)"):
        travrs.OnnxBackbone(flat)
    # an image input but a rank-2 output
    g = helper.make_graph(
        [helper.make_node("ReduceMean", ["image"], ["y"], axes=[2, 3], keepdims=0)],
        "pool",
        [om._input()],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3])],
    )
    pooled = om._save(g, tmp_path / "pooled.onnx")
    with pytest.raises(ValueError, match=r"pooled.onnx: output 'y' must be tokens"):
        travrs.OnnxBackbone(pooled)
    # token count that does not fit the grid: wrong patch size or prefix count
    path = om.patch_mean_model(tmp_path / "m.onnx", prefix=np.zeros((1, 3), np.float32))
    with pytest.raises(ValueError, match="m.onnx: output 'tokens' has 16 tokens"):
        travrs.OnnxBackbone(path, num_prefix_tokens=2)(image)
    with pytest.raises(ValueError, match="check patch_size"):
        travrs.OnnxBackbone(path, patch_size=8)(image)
    with pytest.raises(ValueError, match="input_name"):
        travrs.OnnxBackbone(path, input_name="pixels")


def test_fixed_size_model_and_image_that_do_not_match(tmp_path, rng):
    path = om.patch_mean_model(tmp_path / "fixed.onnx", prefix=np.zeros((1, 3), np.float32), fixed=(32, 32))
    b = travrs.OnnxBackbone(path)
    assert b(rng.integers(0, 256, (32, 32, 3), dtype=np.uint8)).shape == (2, 2, 3)
    assert b(rng.integers(0, 256, (36, 30, 3), dtype=np.uint8)).shape == (2, 2, 3)  # rounds to 32x32
    with pytest.raises(ValueError, match="fixed 32x32 input"):
        b(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))


def test_metadata_patch_size_and_prefix(tmp_path, image):
    path = om.patch_mean_model(
        tmp_path / "meta.onnx",
        prefix=np.zeros((2, 3), np.float32),
        metadata={"travrs.patch_size": "16", "travrs.num_prefix_tokens": "2"},
    )
    assert travrs.OnnxBackbone(path).num_prefix_tokens == 2
    with pytest.raises(ValueError, match="exported with patch_size 16"):
        travrs.OnnxBackbone(path, patch_size=14)


def test_images_that_are_not_images_or_too_small(tmp_path, rng):
    b = travrs.OnnxBackbone(om.patch_mean_model(tmp_path / "m.onnx"))
    with pytest.raises(ValueError, match="at least one patch"):
        b(rng.integers(0, 256, (10, 64, 3), dtype=np.uint8))
    with pytest.raises(TypeError, match="uint8"):
        b(np.zeros((32, 32, 3), np.float32))
    with pytest.raises(ValueError, match=r"shape \(H, W, 3\)"):
        b(np.zeros((32, 32), np.uint8))


def test_providers(tmp_path):
    import onnxruntime as ort

    path = om.patch_mean_model(tmp_path / "m.onnx")
    assert travrs.OnnxBackbone(path).providers == ["CPUExecutionProvider"]
    assert travrs.OnnxBackbone(path, providers="cpu").session.get_providers()[0] == "CPUExecutionProvider"
    if "CUDAExecutionProvider" in ort.get_available_providers():
        assert travrs.OnnxBackbone(path, providers="cuda").providers[0] == "CUDAExecutionProvider"
    else:
        with pytest.raises(ValueError, match="CUDAExecutionProvider is not available.*onnxruntime-gpu"):
            travrs.OnnxBackbone(path, providers="cuda")
    with pytest.raises(ValueError, match="NoSuchExecutionProvider"):
        travrs.OnnxBackbone(path, providers=["NoSuchExecutionProvider"])


def test_handcrafted_backbone_grid():
    b = travrs.HandcraftedBackbone(patch_size=16)
    img = np.zeros((360, 480, 3), np.uint8)
    assert b(img).shape == (23, 30, 25)
    assert b.patch_size == 16 and b.dim == 25
    with pytest.raises(ValueError, match="at least one patch"):
        b(np.zeros((8, 480, 3), np.uint8))
    with pytest.raises(ValueError, match="patch_size"):
        travrs.HandcraftedBackbone(0)


@pytest.mark.filterwarnings("ignore:Specified provider:UserWarning")  # onnxruntime's own fallback warning
def test_provider_that_fails_to_start_is_an_error(tmp_path, monkeypatch):
    """onnxruntime lists CUDA but silently runs on the CPU when it cannot start
    it (missing CUDA libraries): that is reported, not hidden."""
    import onnxruntime as ort

    if "CUDAExecutionProvider" in ort.get_available_providers():
        pytest.skip("this onnxruntime has a working CUDA provider")
    path = om.patch_mean_model(tmp_path / "m.onnx")
    real = ort.get_available_providers()
    monkeypatch.setattr(ort, "get_available_providers", lambda: ["CUDAExecutionProvider"] + list(real))
    with pytest.raises(ValueError, match="could not be started.*CPUExecutionProvider"):
        travrs.OnnxBackbone(path, providers="cuda")
