"""Argument types shared by the commands: one size format (``WxH``), paths that must exist, ``rgb=PATH``
model overrides, numbers in range. Each raises :class:`argparse.ArgumentTypeError`, so argparse names the
argument and exits with status 2."""

from __future__ import annotations

import argparse
from pathlib import Path

from fastobstacle._validate import parse_size as parse_size  # the one WxH parser, shared with train/



def existing_path(text: str) -> Path:
    """A file or folder that exists."""
    p = Path(text)
    if not p.exists():
        raise argparse.ArgumentTypeError(f"{text} does not exist")
    return p


def existing_file(text: str) -> Path:
    p = existing_path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"{text} is not a file")
    return p


def existing_dir(text: str) -> Path:
    p = existing_path(text)
    if not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is not a folder")
    return p


def model_override(text: str) -> tuple[str, Path]:
    """``rgb=PATH`` or ``rgbd=PATH`` → ``("rgb", Path)``."""
    key, sep, value = text.partition("=")
    if not sep or key not in ("rgb", "rgbd") or not value:
        raise argparse.ArgumentTypeError(f"expected rgb=PATH or rgbd=PATH, got {text!r}")
    return key, Path(value)


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {v}")
    return v


def fraction(text: str) -> float:
    """A number in [0, 1]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {v}")
    return v


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {v}")
    return v
