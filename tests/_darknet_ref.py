"""An independent, plain NumPy forward pass of a Darknet YOLO network, written from Darknet's definitions, for
checking the ONNX graphs :mod:`fastobstacle.detection.darknet` builds. It parses nothing itself beyond the cfg's
key=value lines and computes in float64. Also a writer of Darknet weights files that does not use the library.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

#: A minimal valid YOLO cfg: conv (BN, leaky), maxpool, conv, one head of 3 anchors and 1 class.
SMALL = """[net]
width=32
height=32
channels=3

[convolutional]
batch_normalize=1
filters=4
size=3
stride=1
pad=1
activation=leaky

[maxpool]
size=2
stride=2

[convolutional]
size=1
filters=18
activation=linear

[yolo]
mask=0,1,2
anchors=4,4, 8,8, 12,12
classes=1
num=3
"""
#: 4 (biases) + 3 · 4 (BN) + 4·3·3·3 (kernel) + 18 + 18·4
SMALL_FLOATS = 4 + 12 + 108 + 18 + 72


def cfg_sections(text: str) -> list[tuple[str, dict[str, str]]]:
    out: list[tuple[str, dict[str, str]]] = []
    for raw in text.splitlines():
        line = raw.split("#")[0].strip()
        if not line:
            continue
        if line.startswith("["):
            out.append((line[1:-1], {}))
        else:
            k, v = line.split("=", 1)
            out[-1][1][k.strip()] = v.strip()
    return out


def write_weights_file(path, params: list[np.ndarray], major=0, minor=2, revision=0, seen=123456) -> None:
    """Darknet's layout, by hand: int32 major, minor, revision; uint64 seen (int32 before format 0.2)."""
    with open(path, "wb") as f:
        np.array([major, minor, revision], "<i4").tofile(f)
        np.array([seen], "<u8" if major * 10 + minor >= 2 else "<i4").tofile(f)
        for p in params:
            np.asarray(p, "<f4").tofile(f)


def random_params(sections, channels: int, rng: np.random.Generator, tiny_var_channels: int = 2):
    """Random conv parameters in Darknet's file order, and per conv layer a dict of them (float32).

    A few BN channels get a tiny variance and scale, where Darknet's ``sqrt(var) + eps`` and the textbook
    ``sqrt(var + eps)`` differ by a factor of about 10, so the test can tell the two apart."""
    flat: list[np.ndarray] = []
    per_layer: dict[int, dict[str, np.ndarray]] = {}
    c_out: list[int] = []
    for i, (kind, o) in enumerate(sections[1:]):
        prev = c_out[i - 1] if i else channels
        if kind == "convolutional":
            n, k, g = int(o["filters"]), int(o.get("size", 1)), int(o.get("groups", 1))
            fan_in = prev // g * k * k
            d = {"biases": rng.normal(0, 0.1, n).astype(np.float32)}
            if int(o.get("batch_normalize", 0)):
                d["scales"] = rng.uniform(0.5, 1.5, n).astype(np.float32)
                d["mean"] = rng.normal(0, 0.2, n).astype(np.float32)
                d["var"] = rng.uniform(0.5, 2.0, n).astype(np.float32)
                d["var"][:tiny_var_channels] = 1e-8
                d["scales"][:tiny_var_channels] = 1e-4
            d["weights"] = (rng.normal(0, 1.0, (n, prev // g, k, k)) / np.sqrt(fan_in)).astype(np.float32)
            flat += [d["biases"]] + ([d["scales"], d["mean"], d["var"]] if "scales" in d else []) + [d["weights"]]
            per_layer[i] = d
            c_out.append(n)
        elif kind == "route":
            refs = [int(v) for v in o["layers"].split(",")]
            g = int(o.get("groups", 1))
            c_out.append(sum(c_out[r if r >= 0 else i + r] // g for r in refs))
        else:
            c_out.append(prev)
    return flat, per_layer


def _act(x: np.ndarray, name: str) -> np.ndarray:
    if name == "leaky":
        return np.where(x > 0, x, 0.1 * x)
    if name == "linear":
        return x
    if name == "relu":
        return np.maximum(x, 0)
    if name == "logistic":
        return 1 / (1 + np.exp(-x))
    if name == "tanh":
        return np.tanh(x)
    if name == "mish":
        return x * np.tanh(np.log1p(np.exp(x)))
    if name == "swish":
        return x / (1 + np.exp(-x))
    raise ValueError(name)


def _conv(x: np.ndarray, w: np.ndarray, stride: int, pad: int, groups: int) -> np.ndarray:
    """x (C, H, W), w (N, C/g, k, k): cross-correlation with zero padding, as Darknet's im2col + gemm."""
    k = w.shape[2]
    xp = np.pad(x, ((0, 0), (pad, pad), (pad, pad)))
    win = sliding_window_view(xp, (k, k), axis=(1, 2))[:, ::stride, ::stride]  # (C, OH, OW, k, k)
    cg, ng = x.shape[0] // groups, w.shape[0] // groups
    outs = [np.einsum("chwij,ncij->nhw", win[g * cg:(g + 1) * cg], w[g * ng:(g + 1) * ng]) for g in range(groups)]
    return np.concatenate(outs, axis=0)


def _maxpool(x: np.ndarray, size: int, stride: int, padding: int) -> np.ndarray:
    """Darknet: windows start at -padding/2 (integer), out = (H + padding - size) / stride + 1, and cells
    outside the map never take part (they count as -inf)."""
    c, h, w = x.shape
    before = padding // 2
    oh, ow = (h + padding - size) // stride + 1, (w + padding - size) // stride + 1
    big = np.full((c, h + padding + size, w + padding + size), -np.inf)
    big[:, before:before + h, before:before + w] = x
    out = np.empty((c, oh, ow))
    for i in range(oh):
        for j in range(ow):
            out[:, i, j] = big[:, i * stride:i * stride + size, j * stride:j * stride + size].max(axis=(1, 2))
    return out


def forward(sections, per_layer, image: np.ndarray) -> np.ndarray:
    """image (C, H, W) float → (N, 5 + nc) rows: cx, cy, w, h in input pixels, sigmoid(obj), sigmoid(cls);
    heads in cfg order, each ordered by grid row, column, anchor."""
    net = sections[0][1]
    net_w, net_h = int(net["width"]), int(net["height"])
    x = image.astype(np.float64)
    outs: list[np.ndarray] = []
    rows: list[np.ndarray] = []
    for i, (kind, o) in enumerate(sections[1:]):
        if kind == "convolutional":
            d = per_layer[i]
            k = int(o.get("size", 1))
            pad = k // 2 if int(o.get("pad", 0)) else int(o.get("padding", 0))
            y = _conv(x, d["weights"].astype(np.float64), int(o.get("stride", 1)), pad, int(o.get("groups", 1)))
            if "scales" in d:
                y = (y - d["mean"][:, None, None]) / (np.sqrt(d["var"].astype(np.float64)) + 1e-6)[:, None, None]
                y = y * d["scales"][:, None, None]
            y = y + d["biases"][:, None, None]
            x = _act(y, o.get("activation", "logistic"))
        elif kind == "maxpool":
            stride = int(o.get("stride", 1))
            size = int(o.get("size", stride))
            x = _maxpool(x, size, stride, int(o.get("padding", size - 1)))
        elif kind == "route":
            g, gid = int(o.get("groups", 1)), int(o.get("group_id", 0))
            parts = []
            for r in (int(v) for v in o["layers"].split(",")):
                src = outs[r if r >= 0 else i + r]
                n = src.shape[0] // g
                parts.append(src[gid * n:(gid + 1) * n])
            x = np.concatenate(parts, axis=0)
        elif kind == "shortcut":
            r = int(o["from"])
            x = _act(x + outs[r if r >= 0 else i + r], o.get("activation", "linear"))
        elif kind == "upsample":
            s = int(o.get("stride", 2))
            x = x.repeat(s, axis=1).repeat(s, axis=2)
        elif kind == "yolo":
            mask = [int(v) for v in o["mask"].split(",")]
            anchors = np.array([float(v) for v in o["anchors"].split(",")]).reshape(-1, 2)[mask]
            nc = int(o["classes"])
            sxy = float(o.get("scale_x_y", 1.0))
            _, gh, gw = x.shape
            t = x.reshape(len(mask), 5 + nc, gh, gw)
            sig = 1 / (1 + np.exp(-t))
            head = np.empty((gh, gw, len(mask), 5 + nc))
            for r in range(gh):
                for c in range(gw):
                    for a in range(len(mask)):
                        head[r, c, a, 0] = (sig[a, 0, r, c] * sxy - (sxy - 1) / 2 + c) / gw * net_w
                        head[r, c, a, 1] = (sig[a, 1, r, c] * sxy - (sxy - 1) / 2 + r) / gh * net_h
                        head[r, c, a, 2] = np.exp(t[a, 2, r, c]) * anchors[a, 0]
                        head[r, c, a, 3] = np.exp(t[a, 3, r, c]) * anchors[a, 1]
                        head[r, c, a, 4:] = sig[a, 4:, r, c]
            rows.append(head.reshape(-1, 5 + nc))
        else:
            raise ValueError(kind)
        outs.append(x)
    return np.concatenate(rows, axis=0)
