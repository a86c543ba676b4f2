"""Sparse-to-Dense: a small CNN that turns RGB + sparse LiDAR depth into dense depth (SPEC §5), on onnxruntime.

The shipped model (``models/s2d.onnx``, trained by :mod:`fastobstacle.train.s2d` on the simulated drone set)
is fully convolutional; any image size works (it is padded to a multiple of 8 and cropped back). Usually
reached through :func:`fastobstacle.densify`::

    dense = fo.densify(sparse, "s2d", rgb=rgb)                 # the thesis's Sparse-to-Dense input
    kept = fo.densify(sparse, "s2d_filtered", rgb=rgb)         # ... kept only within 3 px of a sample
"""

from __future__ import annotations

import logging
import threading
import time
from os import PathLike
from typing import Any

import numpy as np

from fastobstacle import _onnx
from fastobstacle._validate import as_number
from fastobstacle._core import InvalidInputError
from fastobstacle.images import as_rgb_u8

log = logging.getLogger(__name__)

#: The network's depth unit when the model does not record one (``fastobstacle.depth_scale``): it reads
#: sparse depth / DEPTH_SCALE and predicts depth / DEPTH_SCALE (metres).
DEPTH_SCALE = 10.0
_MULTIPLE = 8  # three stride-2 stages


class SparseToDense:
    """The Sparse-to-Dense network on onnxruntime. Safe to share between threads (onnxruntime sessions are)."""

    def __init__(self, session: Any, *, depth_scale: float = DEPTH_SCALE, multiple: int = _MULTIPLE,
                 color: str = "rgb") -> None:
        self.session = session
        self.depth_scale = float(depth_scale)
        #: Height and width are padded to a multiple of this (the model's ``fastobstacle.input_multiple``).
        self.multiple = int(multiple)
        #: Colour order the network takes (``fastobstacle.input_color``); images are given in RGB order.
        self.color = color
        self._input = session.get_inputs()[0].name
        shape = session.get_inputs()[0].shape
        if len(shape) != 4 or shape[1] != 5:
            raise InvalidInputError(f"path: expected a model with input [B, 5, H, W] (RGB, depth, mask), got {shape}")

    def __repr__(self) -> str:
        return f"SparseToDense(depth_scale={self.depth_scale})"

    @classmethod
    def from_onnx(cls, path: str | PathLike, *, threads: int | None = 2,
                  providers: list[str] | None = None, depth_scale: float | None = None,
                  spinning: bool = False) -> SparseToDense:
        """Loads a model (:func:`fastobstacle._onnx.session`). ``depth_scale`` defaults to the model's
        ``fastobstacle.depth_scale`` (else :data:`DEPTH_SCALE`); an explicit one that contradicts the model
        is used, with a warning. Idle threads do not spin by default: the detector runs right after this
        model, and threads left spinning here would steal its cores."""
        session = _onnx.session(path, threads=threads, providers=providers, spinning=spinning)
        c = _onnx.contract_of(session)
        _onnx.check_task(c, "s2d", str(path))
        scale = _onnx.resolve("depth_scale", depth_scale, c.depth_scale, DEPTH_SCALE, source=str(path))
        scale = as_number(scale, "depth_scale")
        if not (np.isfinite(scale) and scale > 0):
            raise InvalidInputError(f"depth_scale: must be finite and > 0, got {scale}")
        return cls(session, depth_scale=scale, multiple=c.input_multiple or _MULTIPLE, color=c.input_color or "rgb")

    @classmethod
    def default(cls, *, threads: int | None = 2) -> SparseToDense:
        """The shipped model."""
        return cls.from_onnx(_onnx.packaged("s2d"), threads=threads)

    def predict(self, rgb: np.ndarray, sparse: np.ndarray, sample_mask: np.ndarray | None = None) -> np.ndarray:
        """Dense float32 (H, W) depth in metres from ``rgb`` (H, W, 3) uint8 **RGB order** and ``sparse``
        (H, W) metres, 0 = no sample (or ``sample_mask`` says which pixels are samples)."""
        img = as_rgb_u8(rgb, "rgb")
        d = np.asarray(sparse)
        if not isinstance(sparse, np.ndarray) or d.dtype not in (np.float32, np.float64):
            raise TypeError(f"sparse: expected a float32/float64 NumPy array, got "
                            f"{getattr(sparse, 'dtype', type(sparse).__name__)}")
        if d.shape != img.shape[:2]:
            raise InvalidInputError(f"sparse: expected shape {img.shape[:2]} (that of rgb), got {d.shape}")
        if img.shape[0] < 1 or img.shape[1] < 1:
            raise InvalidInputError(f"rgb: is empty (shape {img.shape})")
        with np.errstate(invalid="ignore"):
            mask = (np.isfinite(d) & (d > 0)) if sample_mask is None else np.asarray(sample_mask).astype(bool)
        if mask.shape != d.shape:
            raise InvalidInputError(f"sample_mask: expected shape {d.shape}, got {mask.shape}")
        h, w = d.shape
        ph, pw = -h % self.multiple, -w % self.multiple
        x = np.zeros((1, 5, h + ph, w + pw), np.float32)
        x[0, :3, :h, :w] = (img if self.color == "rgb" else img[..., ::-1]).transpose(2, 0, 1) * np.float32(1 / 255)
        x[0, 3, :h, :w] = np.where(mask, d, 0) / self.depth_scale
        x[0, 4, :h, :w] = mask
        if ph or pw:
            # edge-replicate the colour into the padding (zeros there would look like a black border)
            x[0, :3] = np.pad(x[0, :3, :h, :w], ((0, 0), (0, ph), (0, pw)), mode="edge")
        t0 = time.perf_counter()
        y = self.session.run(None, {self._input: x})[0]
        log.debug("s2d %dx%d in %.1f ms", w, h, (time.perf_counter() - t0) * 1e3)
        return np.ascontiguousarray(y[0, 0, :h, :w] * np.float32(self.depth_scale), dtype=np.float32)


_default: SparseToDense | None = None
_lock = threading.Lock()


def default_model() -> SparseToDense:
    """The shipped model, loaded once per process (two onnxruntime threads)."""
    global _default
    with _lock:
        if _default is None:
            _default = SparseToDense.default()
        return _default
