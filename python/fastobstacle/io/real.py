"""Real RGB + measured-depth frames for evaluation, each with where it came from and its licence.

- **Middlebury 2014 Motorcycle** — shipped by scikit-image (:func:`fastobstacle.io.middlebury.middlebury_motorcycle`):
  a structured-light ground truth, 2.1–5.0 m.
- **TUM RGB-D office frame** — ``TUM_color.png`` + ``TUM_depth.png`` (uint16, metres = value / 5000, 0 = no reading)
  in a folder the caller names (the project's copy: ``../shared/data/real/``; CC BY 4.0, Sturm et al. 2012,
  as kept in Open3D's test data at commit 47e55ea9, MIT); a Kinect v1, 1.5–9.3 m.

:func:`real_frames` gathers every one that can be had here; nothing is downloaded. A file whose checksum
differs from the recorded one is still read, with a warning (it is not the frame the numbers were measured on).
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fastobstacle._extras import available
from fastobstacle.errors import InvalidInputError

log = logging.getLogger(__name__)

#: sha256 of the TUM frame's files (../shared/data/README.md).
TUM_SHA256 = {"TUM_color.png": "a84f24b35cfa73f3180d63a6f6068cbae637ff5c3612c8ef05882ce3979607cc",
              "TUM_depth.png": "a27d96e82731bc84a7af16704837ff7c5492c132ca875af6dcf47685ee6c94a4"}
#: TUM's depth PNG units per metre.
TUM_DEPTH_SCALE = 5000.0
#: TUM's default intrinsics (the sequence's own were not kept with the frame): fx = fy = 525 at 640 px wide.
TUM_HFOV_DEG = float(np.degrees(2 * np.arctan(320 / 525.0)))
#: Middlebury Motorcycle's horizontal field of view from its focal length (994.978 px) at 741 px wide.
MIDDLEBURY_HFOV_DEG = float(np.degrees(2 * np.arctan(741 / 2 / 994.978)))


@dataclass(frozen=True)
class RealFrame:
    """One real frame: ``rgb`` (H×W×3 uint8 RGB), ``depth`` (H×W float32 metres, NaN = no reading), and what a
    report needs to say about it."""

    name: str
    rgb: np.ndarray
    depth: np.ndarray
    sensor: str
    source: str
    licence: str
    hfov_deg: float


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def tum_frame(folder: str | Path) -> RealFrame:
    """The TUM RGB-D frame in ``folder`` (``TUM_color.png``, ``TUM_depth.png``)."""
    folder = Path(folder)
    color, depth_png = folder / "TUM_color.png", folder / "TUM_depth.png"
    for p in (color, depth_png):
        if not p.is_file():
            raise InvalidInputError(f"real data: {p} is missing (the TUM frame is TUM_color.png + TUM_depth.png)")
        if _sha256(p) != TUM_SHA256[p.name]:
            log.warning("%s: checksum differs from the recorded TUM frame", p)
    bgr = cv2.imread(str(color), cv2.IMREAD_COLOR)
    raw = cv2.imread(str(depth_png), cv2.IMREAD_UNCHANGED)
    if bgr is None or raw is None or raw.dtype != np.uint16:
        raise InvalidInputError(f"real data: cannot read the TUM frame in {folder} (colour PNG + uint16 depth PNG)")
    depth = np.where(raw > 0, raw.astype(np.float32) / TUM_DEPTH_SCALE, np.nan).astype(np.float32)
    return RealFrame("TUM RGB-D office (fr1)", np.ascontiguousarray(bgr[..., ::-1]), depth, "Kinect v1",
                     "TUM RGB-D benchmark via Open3D test data @47e55ea9", "CC BY 4.0", TUM_HFOV_DEG)


def middlebury_frame() -> RealFrame:
    from fastobstacle.io.middlebury import middlebury_motorcycle

    rgb, depth = middlebury_motorcycle()
    return RealFrame("Middlebury 2014 Motorcycle", rgb, depth, "structured light (stereo ground truth)",
                     "Middlebury 2014 via scikit-image", "Middlebury: free for research; scikit-image BSD-3",
                     MIDDLEBURY_HFOV_DEG)


def real_frames(folders: list[str | Path] | None = None, *, middlebury: bool = True) -> list[RealFrame]:
    """Every real frame that can be had: Middlebury (if scikit-image is installed and ``middlebury``) and the
    TUM frame of each folder in ``folders`` that holds one."""
    frames = []
    if middlebury and available("skimage"):
        frames.append(middlebury_frame())
    elif middlebury:
        log.warning("real data: scikit-image is not installed, so the Middlebury frame is left out")
    for f in folders or []:
        frames.append(tum_frame(f))
    if not frames:
        raise InvalidInputError("real data: no real frame available (install scikit-image, or name a folder with the TUM frame)")
    return frames
