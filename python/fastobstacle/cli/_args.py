"""Argument types shared by the commands: one size format (``WxH``), paths that must exist, ``rgb=PATH``
model overrides, numbers in range. Each raises :class:`argparse.ArgumentTypeError`, so argparse names the
argument and exits with status 2."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any
from pathlib import Path

from fastobstacle._validate import check_int, check_number, check_probability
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


def _from_text(text: str, convert: Callable[[str], Any], check: Callable[[Any], Any]) -> Any:
    """``check(convert(text))``, its error as argparse's: the rule itself is the library's one (``_validate``)."""
    try:
        value = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {'an integer' if convert is int else 'a number'}, got {text!r}") from None
    try:
        return check(value)
    except (TypeError, ValueError) as exc:   # InvalidInputError is a ValueError
        raise argparse.ArgumentTypeError(str(exc).removeprefix("value: ") or f"invalid value {text!r}") from None


def positive_int(text: str) -> int:
    """An integer ≥ 1."""
    return _from_text(text, int, lambda v: check_int(v, "value", min=1))


def fraction(text: str) -> float:
    """A number in [0, 1]."""
    return _from_text(text, float, lambda v: check_probability(v, "value"))


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _from_text(text, float, lambda v: check_number(v, "value", min=0.0, min_open=True))
