"""Published depth models by name, for users with internet access: ``DepthModel.from_pretrained(name)``.

Nothing here runs unless asked for: the default model is the shipped one, and the tests and CI serve their own
small file on 127.0.0.1. A name resolves to a :class:`PretrainedSpec` — where the ONNX file is published, its
SHA-256 and size, and how to feed and read it (the model's contract, since published files carry none). The
file is downloaded once into the cache folder (``$FASTOBSTACLE_CACHE``, else ``~/.cache/fastobstacle``), to a
temporary name, checked against the SHA-256, and only then renamed into place; a file that fails the check is
deleted and the call raises :class:`ChecksumError`. A cached file is checked again before each load.

The registry's checksums are as published by other projects that pin these files (named in each entry's
``checksum_source``); they were not computed here, as this project's machines reach no model hosts. A wrong
one fails safe: the download is refused.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from fastobstacle.errors import ChecksumError, InvalidInputError, ModelDownloadError

log = logging.getLogger(__name__)

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class PretrainedSpec:
    """A published ONNX depth model and its contract (see :meth:`fastobstacle.DepthModel.from_onnx`)."""

    url: str
    sha256: str
    input_size: tuple[int, int]        # (height, width) fed to the network
    output: str                        # an encoding of fastobstacle.depth.model
    color: str = "rgb"
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    std: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size_bytes: int | None = None
    licence: str = ""
    description: str = ""
    checksum_source: str = ""

    def __post_init__(self) -> None:
        if len(self.sha256) != 64 or any(c not in "0123456789abcdef" for c in self.sha256):
            raise InvalidInputError(f"sha256: expected 64 lowercase hex digits, got {self.sha256!r}")
        if not self.url.startswith(("https://", "http://")):
            raise InvalidInputError(f"url: expected an http(s) URL, got {self.url!r}")


_DA2 = "https://huggingface.co/onnx-community/depth-anything-v2-small/resolve/main/onnx/"

#: Known models. Depth Anything V2 Small is Apache-2.0 (its larger siblings are not: CC BY-NC 4.0). It outputs
#: relative inverse depth (disparity up to scale and shift), so its depth is made metric by the drone's own
#: motion (fastobstacle.obstacles.metric_scale) before the metric presets apply. 518 px wide, 392 high keeps
#: 4:3 frames' aspect in 14 px patches.
PRETRAINED: dict[str, PretrainedSpec] = {
    "depth-anything-v2-small": PretrainedSpec(
        url=_DA2 + "model.onnx", sha256="afb6a5c28f3b6bf1618c6e43f02073ef9dfdc70e937502d51603e57b0a1df10c",
        input_size=(392, 518), output="relative_inverse", mean=IMAGENET_MEAN, std=IMAGENET_STD,
        licence="Apache-2.0", description="Depth Anything V2 Small (ViT-S + DPT, 24.8M parameters), float32, ~99 MB",
        checksum_source="the bapirlo project's MODEL_SHA256 for the same URL"),
    "depth-anything-v2-small-int8": PretrainedSpec(
        url=_DA2 + "model_int8.onnx", sha256="01aa7a23de3f4a0ee1a2bb9997e6918104c85a9f95dea46d27b9b3fb0c6b9001",
        input_size=(392, 518), output="relative_inverse", mean=IMAGENET_MEAN, std=IMAGENET_STD, size_bytes=27_258_801,
        licence="Apache-2.0", description="Depth Anything V2 Small quantised to int8, ~27 MB",
        checksum_source="a model manifest pinning the same URL (SHA-256 and size)"),
}


def cache_dir() -> Path:
    """Where downloaded models live: ``$FASTOBSTACLE_CACHE``, else ``~/.cache/fastobstacle``, then ``models/``."""
    root = os.environ.get("FASTOBSTACLE_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "fastobstacle") / "models"


def spec_of(name: str, registry: dict[str, PretrainedSpec] | None = None) -> PretrainedSpec:
    reg = PRETRAINED if registry is None else registry
    if not isinstance(name, str) or name not in reg:
        raise InvalidInputError(f"name: {name!r} is not a known model; known: {', '.join(sorted(reg))}")
    return reg[name]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def fetch(name: str, *, registry: dict[str, PretrainedSpec] | None = None, folder: str | Path | None = None,
          timeout_s: float = 60.0, progress=None) -> Path:
    """The verified local file of model ``name``: from the cache, or downloaded once (module docstring).
    ``progress(done_bytes, total_bytes_or_None)`` is called while downloading."""
    spec = spec_of(name, registry)
    folder = cache_dir() if folder is None else Path(folder)
    path = folder / f"{name}-{spec.sha256[:12]}.onnx"
    if path.exists():
        if _sha256(path) == spec.sha256:
            return path
        log.warning("%s: cached file fails its checksum; downloading again", path)
        path.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    log.info("downloading %s from %s", name, spec.url)
    fd, tmp_name = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".part")
    tmp = Path(tmp_name)
    try:
        h = hashlib.sha256()
        done = 0
        try:
            with os.fdopen(fd, "wb") as out, urllib.request.urlopen(spec.url, timeout=timeout_s) as resp:  # noqa: S310 (http(s) only, checked)
                total = resp.headers.get("Content-Length")
                total_n = int(total) if total and total.isdigit() else None
                for block in iter(lambda: resp.read(1 << 20), b""):
                    out.write(block)
                    h.update(block)
                    done += len(block)
                    if progress is not None:
                        progress(done, total_n)
        except OSError as exc:   # URLError and HTTPError are OSErrors
            raise ModelDownloadError(f"{name}: could not download {spec.url}: {exc}") from exc
        got = h.hexdigest()
        if got != spec.sha256:
            raise ChecksumError(f"{name}: the file from {spec.url} has SHA-256 {got}, not the registry's {spec.sha256} "
                                f"({done} bytes); it was deleted")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
