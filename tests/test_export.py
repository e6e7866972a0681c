"""travrs export-dino: the CLI without torch (clear errors), and, where torch
and timm are installed, a round trip of a randomly initialised ViT-S/16
through ONNX into OnnxBackbone (no weights are downloaded)."""

from __future__ import annotations

import numpy as np
import pytest

from travrs import cli


def test_help_lists_the_subcommand(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["export-dino", "--help"])
    assert e.value.code == 0
    assert "--timm-model" in capsys.readouterr().out


def test_missing_checkpoint_is_a_clear_error(tmp_path, capsys):
    assert cli.main(["export-dino", str(tmp_path / "none"), str(tmp_path / "o.onnx")]) == 2
    assert "checkpoint not found" in capsys.readouterr().err


def test_without_torch_says_how_to_install(tmp_path, capsys):
    try:
        import torch  # noqa: F401

        pytest.skip("torch is installed")
    except ImportError:
        pass
    (tmp_path / "hf").mkdir()
    assert cli.main(["export-dino", str(tmp_path / "hf"), str(tmp_path / "o.onnx")]) == 2
    assert "pip install travrs[export]" in capsys.readouterr().err
    assert not (tmp_path / "o.onnx").exists()


def test_timm_round_trip(tmp_path):
    torch = pytest.importorskip("torch")
    timm = pytest.importorskip("timm")
    pytest.importorskip("onnxruntime")
    import travrs
    from travrs.export import export_dino

    name = "vit_small_patch16_224"  # same architecture as DINOv3 ViT-S/16 minus its RoPE; random weights
    m = timm.create_model(name, pretrained=False, num_classes=0, dynamic_img_size=True)
    torch.save(m.state_dict(), tmp_path / "w.pth")
    out = export_dino(tmp_path / "w.pth", tmp_path / "vit.onnx", model_name=name, size=(64, 96))
    b = travrs.OnnxBackbone(out)
    assert b.num_prefix_tokens == 1
    img = np.random.default_rng(0).integers(0, 256, (80, 112, 3), dtype=np.uint8)
    f = b(img)
    with torch.no_grad():
        ref = m.eval().forward_features(torch.from_numpy(b.preprocess(img)))[0, 1:].numpy()
    assert f.shape == (5, 7, 384)
    np.testing.assert_allclose(f.reshape(-1, 384), ref, atol=1e-3)
