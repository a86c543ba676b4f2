"""Darknet ``.weights`` files: reading, writing, batch-norm fusion."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
import numpy as np
from fastobstacle._core import InvalidInputError
from fastobstacle.detection.darknet.cfg import StrPath, Network

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------------------ weights


@dataclass(frozen=True)
class ConvWeights:
    """One convolutional layer's parameters as read from the weights file (float32)."""

    biases: np.ndarray
    weights: np.ndarray  # (filters, in_channels / groups, size, size)
    scales: np.ndarray | None = None
    rolling_mean: np.ndarray | None = None
    rolling_variance: np.ndarray | None = None


@dataclass(frozen=True)
class DarknetWeights:
    """A weights file: its header and the parameters of each convolutional layer, by layer index."""

    version: tuple[int, int, int]
    seen: int
    layers: dict[int, ConvWeights]


def header_size(major: int, minor: int) -> int:
    """Bytes of the header: three int32, then ``seen`` as uint64 from format 0.2 on, int32 before."""
    return 12 + (8 if (major * 10 + minor) >= 2 and major < 1000 and minor < 1000 else 4)


def read_weights(weights: StrPath, network: Network) -> DarknetWeights:
    """Reads a Darknet weights file for ``network``.

    Raises :class:`~fastobstacle.InvalidInputError` when the file does not hold exactly the parameters the cfg
    needs, saying how many float32 values were expected and how many were found.
    """
    path = Path(weights)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise OSError(f"weights: cannot read {path}: {exc.strerror or exc}") from None
    if len(data) < 12:
        raise InvalidInputError(f"weights: {path} is {len(data)} bytes, too short for a Darknet header (≥ 16 bytes)")
    major, minor, revision = (int(v) for v in np.frombuffer(data, "<i4", 3))
    hsize = header_size(major, minor)
    if len(data) < hsize:
        raise InvalidInputError(f"weights: {path} is {len(data)} bytes, too short for its {hsize}-byte header")
    seen = int(np.frombuffer(data, "<u8" if hsize == 20 else "<i4", 1, 12)[0])
    body = len(data) - hsize
    expected = network.n_weights
    if body % 4 or body // 4 != expected:
        found = f"{body // 4} float32 values" + (f" and {body % 4} stray bytes" if body % 4 else "")
        raise InvalidInputError(
            f"weights: {path} does not fit the cfg: expected {expected} float32 parameters after the {hsize}-byte "
            f"header (version {major}.{minor}.{revision}), found {found} ({len(data)} bytes in all)")
    floats = np.frombuffer(data, "<f4", expected, hsize)
    out: dict[int, ConvWeights] = {}
    pos = 0

    def take(n: int) -> np.ndarray:
        nonlocal pos
        chunk = floats[pos:pos + n]
        pos += n
        return chunk

    for lay in network.layers:
        if lay.type != "convolutional":
            continue
        p = lay.params
        n = p["filters"]
        biases = take(n)
        scales = mean = var = None
        if p["batch_normalize"]:
            scales, mean, var = take(n), take(n), take(n)
        kernel = take(n * (p["in_channels"] // p["groups"]) * p["size"] ** 2)
        out[lay.index] = ConvWeights(
            biases=biases, weights=kernel.reshape(n, p["in_channels"] // p["groups"], p["size"], p["size"]),
            scales=scales, rolling_mean=mean, rolling_variance=var)
    log.debug("read %d parameters of %d conv layers from %s (version %d.%d.%d, seen %d)",
              expected, len(out), path, major, minor, revision, seen)
    return DarknetWeights(version=(major, minor, revision), seen=seen, layers=out)


def write_weights(path: StrPath, params: list[np.ndarray], *, version: tuple[int, int, int] = (0, 2, 0),
                  seen: int = 0) -> None:
    """Writes a Darknet weights file: the header for ``version``, then ``params`` as float32 in order (each
    conv layer's biases, [scales, rolling mean, rolling variance,] weights). For tests and tooling."""
    major, minor, revision = version
    head = np.array([major, minor, revision], "<i4").tobytes()
    head += np.array([seen], "<u8" if header_size(major, minor) == 20 else "<i4").tobytes()
    body = b"".join(np.ascontiguousarray(p, "<f4").tobytes() for p in params)
    Path(path).write_bytes(head + body)


#: Darknet normalises with ``(x − mean) / (sqrt(var) + 1e-6)`` (the epsilon outside the square root).
DARKNET_BN_EPS = 1e-6


def fuse_batchnorm(w: ConvWeights) -> tuple[np.ndarray, np.ndarray]:
    """The kernel and bias of a conv layer with its batch norm folded in, computed in float64 and returned as
    float32: ``scale · (conv(x) − mean) / (sqrt(var) + 1e-6) + bias``, Darknet's formula."""
    if w.scales is None:
        return w.weights.astype(np.float32), w.biases.astype(np.float32)
    if w.rolling_mean is None or w.rolling_variance is None:
        raise InvalidInputError("ConvWeights: batch norm scales without rolling_mean and rolling_variance; "
                                "a batch-normalised layer needs all three")
    factor = w.scales.astype(np.float64) / (np.sqrt(w.rolling_variance.astype(np.float64)) + DARKNET_BN_EPS)
    kernel = w.weights.astype(np.float64) * factor[:, None, None, None]
    bias = w.biases.astype(np.float64) - w.rolling_mean.astype(np.float64) * factor
    return kernel.astype(np.float32), bias.astype(np.float32)
