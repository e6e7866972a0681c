"""Small ONNX models built with the onnx helper API, for the backbone tests
and the benchmarks: a hand-built graph of known output, and a ViT-shaped
model (patch-embedding conv, CLS and register tokens, attention blocks) with
fixed random weights, plus its NumPy forward pass."""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17


def _save(graph, path: Path, metadata: Optional[Dict[str, str]] = None) -> Path:
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    for k, v in (metadata or {}).items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def _input(fixed: Optional[Sequence[int]] = None):
    dims: List = [1, 3, "H", "W"] if fixed is None else [1, 3, fixed[0], fixed[1]]
    return helper.make_tensor_value_info("image", TensorProto.FLOAT, dims)


def patch_mean_model(path: Path, patch: int = 16, prefix: Optional[np.ndarray] = None, grid_output: bool = False,
                     fixed: Optional[Sequence[int]] = None, metadata: Optional[Dict[str, str]] = None) -> Path:
    """Output = the mean of each normalised patch: a grid ``(1, 3, h, w)``, or
    tokens ``(1, P + h·w, 3)`` with the constant ``prefix`` tokens ``(P, 3)`` first."""
    nodes = [helper.make_node("AveragePool", ["image"], ["pooled"], kernel_shape=[patch, patch], strides=[patch, patch])]
    inits = []
    if grid_output:
        out = helper.make_tensor_value_info("pooled", TensorProto.FLOAT, [1, 3, "h", "w"])
    else:
        inits.append(numpy_helper.from_array(np.array([1, 3, -1], np.int64), "shape"))
        nodes += [
            helper.make_node("Reshape", ["pooled", "shape"], ["flat"]),
            helper.make_node("Transpose", ["flat"], ["tok"], perm=[0, 2, 1]),
        ]
        if prefix is not None:
            inits.append(numpy_helper.from_array(prefix[None].astype(np.float32), "prefix"))
            nodes.append(helper.make_node("Concat", ["prefix", "tok"], ["tokens"], axis=1))
        else:
            nodes.append(helper.make_node("Identity", ["tok"], ["tokens"]))
        out = helper.make_tensor_value_info("tokens", TensorProto.FLOAT, [1, "N", 3])
    g = helper.make_graph(nodes, "patch_mean", [_input(fixed)], [out], inits)
    return _save(g, path, metadata)


def vit_weights(dim: int = 32, patch: int = 16, registers: int = 0, blocks: int = 2, seed: int = 0) -> Dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    w = {
        "patch_w": rng.standard_normal((dim, 3, patch, patch)) * (1.0 / (3 * patch * patch)) ** 0.5,
        "patch_b": rng.standard_normal(dim) * 0.1,
        "cls": rng.standard_normal((1, 1, dim)),
        "regs": rng.standard_normal((1, registers, dim)),
        "ln_f_s": 1 + 0.1 * rng.standard_normal(dim),
        "ln_f_b": 0.1 * rng.standard_normal(dim),
    }
    for b in range(blocks):
        for n in ("q", "k", "v", "o"):
            w[f"b{b}_{n}"] = rng.standard_normal((dim, dim)) / dim**0.5
        w[f"b{b}_m1"] = rng.standard_normal((dim, 2 * dim)) / dim**0.5
        w[f"b{b}_m2"] = rng.standard_normal((2 * dim, dim)) / (2 * dim) ** 0.5
        for n in ("ln1", "ln2"):
            w[f"b{b}_{n}_s"] = 1 + 0.1 * rng.standard_normal(dim)
            w[f"b{b}_{n}_b"] = 0.1 * rng.standard_normal(dim)
    return {k: v.astype(np.float32) for k, v in w.items()}


def vit_model(path: Path, dim: int = 32, patch: int = 16, registers: int = 0, blocks: int = 2, seed: int = 0) -> Path:
    """A ViT-shaped model: conv patch embedding, CLS (+ registers), single-head
    pre-norm attention blocks with an MLP, final LayerNorm; tokens out."""
    w = vit_weights(dim, patch, registers, blocks, seed)
    inits = [numpy_helper.from_array(v, k) for k, v in w.items() if not (k == "regs" and registers == 0)]
    inits += [
        numpy_helper.from_array(np.array([1, dim, -1], np.int64), "shape"),
        numpy_helper.from_array(np.array(1.0 / np.sqrt(dim), np.float32), "scale"),
    ]
    n = [
        helper.make_node("Conv", ["image", "patch_w", "patch_b"], ["emb"], kernel_shape=[patch, patch], strides=[patch, patch]),
        helper.make_node("Reshape", ["emb", "shape"], ["flat"]),
        helper.make_node("Transpose", ["flat"], ["patches"], perm=[0, 2, 1]),
        helper.make_node("Concat", ["cls"] + (["regs"] if registers else []) + ["patches"], ["x0"], axis=1),
    ]
    x = "x0"
    for b in range(blocks):
        p = f"b{b}_"
        n += [
            helper.make_node("LayerNormalization", [x, p + "ln1_s", p + "ln1_b"], [p + "h"], axis=-1, epsilon=1e-6),
            helper.make_node("MatMul", [p + "h", p + "q"], [p + "Q"]),
            helper.make_node("MatMul", [p + "h", p + "k"], [p + "K"]),
            helper.make_node("MatMul", [p + "h", p + "v"], [p + "V"]),
            helper.make_node("Transpose", [p + "K"], [p + "Kt"], perm=[0, 2, 1]),
            helper.make_node("MatMul", [p + "Q", p + "Kt"], [p + "S0"]),
            helper.make_node("Mul", [p + "S0", "scale"], [p + "S"]),
            helper.make_node("Softmax", [p + "S"], [p + "A"], axis=-1),
            helper.make_node("MatMul", [p + "A", p + "V"], [p + "AV"]),
            helper.make_node("MatMul", [p + "AV", p + "o"], [p + "att"]),
            helper.make_node("Add", [x, p + "att"], [p + "x1"]),
            helper.make_node("LayerNormalization", [p + "x1", p + "ln2_s", p + "ln2_b"], [p + "h2"], axis=-1, epsilon=1e-6),
            helper.make_node("MatMul", [p + "h2", p + "m1"], [p + "m"]),
            helper.make_node("Relu", [p + "m"], [p + "mr"]),
            helper.make_node("MatMul", [p + "mr", p + "m2"], [p + "mlp"]),
            helper.make_node("Add", [p + "x1", p + "mlp"], [p + "x2"]),
        ]
        x = p + "x2"
    n.append(helper.make_node("LayerNormalization", [x, "ln_f_s", "ln_f_b"], ["tokens"], axis=-1, epsilon=1e-6))
    out = helper.make_tensor_value_info("tokens", TensorProto.FLOAT, [1, "N", dim])
    g = helper.make_graph(n, "tiny_vit", [_input()], [out], inits)
    return _save(g, path)


def _ln(x, s, b, eps=1e-6):
    m = x.mean(-1, keepdims=True)
    v = ((x - m) ** 2).mean(-1, keepdims=True)
    return (x - m) / np.sqrt(v + eps) * s + b


def vit_forward(x: np.ndarray, dim: int = 32, patch: int = 16, registers: int = 0, blocks: int = 2, seed: int = 0) -> np.ndarray:
    """NumPy forward pass of :func:`vit_model` on an NCHW tensor: tokens (1, N, D)."""
    w = {k: v.astype(np.float64) for k, v in vit_weights(dim, patch, registers, blocks, seed).items()}
    _, _, H, W = x.shape
    h, ww = H // patch, W // patch
    pt = x[0].reshape(3, h, patch, ww, patch).transpose(1, 3, 0, 2, 4).reshape(h * ww, -1)
    emb = pt @ w["patch_w"].reshape(dim, -1).T + w["patch_b"]
    t = np.concatenate([w["cls"][0], w["regs"][0], emb]) if registers else np.concatenate([w["cls"][0], emb])
    for b in range(blocks):
        p = f"b{b}_"
        hh = _ln(t, w[p + "ln1_s"], w[p + "ln1_b"])
        Q, K, V = hh @ w[p + "q"], hh @ w[p + "k"], hh @ w[p + "v"]
        S = Q @ K.T / np.sqrt(dim)
        A = np.exp(S - S.max(-1, keepdims=True))
        A /= A.sum(-1, keepdims=True)
        t = t + (A @ V) @ w[p + "o"]
        h2 = _ln(t, w[p + "ln2_s"], w[p + "ln2_b"])
        t = t + np.maximum(h2 @ w[p + "m1"], 0) @ w[p + "m2"]
    return _ln(t, w["ln_f_s"], w["ln_f_b"])[None]
