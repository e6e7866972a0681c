"""travrs export-dino: the CLI without torch (clear errors), and, where torch
and timm are installed, a round trip of a randomly initialised ViT-S/16
through ONNX into OnnxBackbone (no weights are downloaded)."""

from __future__ import annotations

from pathlib import Path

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


def test_export_follows_the_command_conventions(tmp_path, capsys):
    """export-dino had its own error handling: no --json/--quiet, raw
    tracebacks for an output under a file or a folder as output, its output
    checked only after the model was loaded."""
    (tmp_path / "hf").mkdir()
    (tmp_path / "afile").write_text("x")
    (tmp_path / "folder.onnx").mkdir()
    cases = [
        ([tmp_path / "none", tmp_path / "o.onnx", "--json"], "checkpoint not found"),
        ([tmp_path / "none", tmp_path / "o.onnx", "-q"], "checkpoint not found"),
        ([tmp_path / "hf", tmp_path / "afile" / "o.onnx"], "output: "),
        ([tmp_path / "hf", tmp_path / "folder.onnx"], "is a folder"),
    ]
    for argv, needle in cases:
        assert cli.main(["export-dino"] + [str(a) for a in argv]) == 2, argv
        out, err = capsys.readouterr()
        assert out == "" and err.startswith("travrs export-dino: ") and err.count("\n") == 1 and needle in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "folder.onnx", "hf"]


def test_a_failed_export_leaves_no_part_file(tmp_path, capsys, monkeypatch):
    """The exporter failing midway (torch stubbed: it writes half a file and
    raises) leaves neither the output nor its temporary file."""
    import contextlib
    import types

    from travrs import export

    def half_export(module, args, path, **kw):
        open(path, "wb").write(b"half an ONNX file")
        raise RuntimeError("tracing failed")

    torch = types.SimpleNamespace(nn=types.SimpleNamespace(Module=object), zeros=lambda *a: None,
                                  no_grad=contextlib.nullcontext, onnx=types.SimpleNamespace(export=half_export))
    model = types.SimpleNamespace(eval=lambda: None)
    monkeypatch.setattr(export, "_import_torch", lambda: torch)
    monkeypatch.setattr(export, "_load_hf", lambda src: ((model, None), 16, 1))
    pytest.importorskip("onnx")
    (tmp_path / "hf").mkdir()
    rc = cli.main(["export-dino", str(tmp_path / "hf"), str(tmp_path / "out" / "v.onnx")])
    err = capsys.readouterr().err
    assert rc == 1 and "internal error" in err
    Path(err.split("traceback in ")[1].split(";")[0]).unlink()  # the internal error's log
    assert list((tmp_path / "out").iterdir()) == []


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
