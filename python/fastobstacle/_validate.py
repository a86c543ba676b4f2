"""Checks and conversions for arrays entering the Rust core.

Everything here is O(1) in the array size except the copies that are unavoidable: a non-contiguous or
negative-stride view, or a non-native byte order, is copied once into a C-contiguous native array (the
kernels read raw row-major memory). Contiguous native arrays go through untouched, without a copy.
"""

from __future__ import annotations

import ipaddress
import math
from collections.abc import Iterable
from typing import cast

import numpy as np
import numpy.typing as npt

from fastobstacle._core import InvalidInputError


def _describe(dtypes: Iterable[np.dtype]) -> str:
    return ", ".join(str(np.dtype(d)) for d in dtypes)


def as_2d(value: object, name: str, dtypes: tuple[npt.DTypeLike, ...], *, allow_empty: bool = False) -> np.ndarray:
    """Returns ``value`` as a native, C-contiguous 2-D array of one of ``dtypes``.

    Raises ``TypeError`` for anything that is not an array of an accepted dtype and
    :class:`~fastobstacle.InvalidInputError` (a ``ValueError``) for a wrong shape.
    """
    if isinstance(value, np.ndarray):
        arr = value
    else:
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name}: expected a NumPy array, got {type(value).__name__} ({exc})") from None
        if arr.dtype == object:
            raise TypeError(f"{name}: expected a NumPy array, got {type(value).__name__}")
    accepted = tuple(np.dtype(d) for d in dtypes)
    if arr.dtype.newbyteorder("=") not in accepted:
        raise TypeError(f"{name}: dtype {arr.dtype} is not supported; expected one of {_describe(accepted)}")
    if arr.ndim != 2:
        raise InvalidInputError(f"{name}: expected a 2-D array, got {arr.ndim}-D with shape {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise InvalidInputError(f"{name}: is empty (shape {arr.shape})")
    if not arr.dtype.isnative:
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return np.ascontiguousarray(arr)


def as_pair(value: object, name: str, *, kind: type = float) -> tuple:
    """A 2-tuple of numbers, or a clear error."""
    try:
        a, b = cast("Iterable[object]", value)  # not iterable or not 2 long: the except below
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a pair of numbers, got {value!r}") from None
    for x in (a, b):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
            raise TypeError(f"{name}: expected a pair of numbers, got {value!r}")
    return kind(a), kind(b)


def as_number(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name}: expected a number, got {type(value).__name__}")
    return float(value)


def as_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            return int(value)
        raise TypeError(f"{name}: expected an integer, got {value!r}")
    return int(value)


# --- scalars of the runtime (ports, addresses, durations) -------------------------------------------------


def check_host(value: object, name: str) -> str:
    """An IPv4 address string (``"127.0.0.1"``), or a clear error."""
    if not isinstance(value, str):
        raise TypeError(f"{name}: expected an IPv4 address string, got {value!r}")
    try:
        ipaddress.IPv4Address(value)
    except ValueError:
        raise InvalidInputError(f"{name}: expected an IPv4 address such as '127.0.0.1', got {value!r}") from None
    return value


def is_loopback(host: str) -> bool:
    return ipaddress.IPv4Address(host).is_loopback


def check_port(value: object, name: str, *, allow_zero: bool = False) -> int:
    """A UDP port (1..65535; 0, "any free port", with ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name}: expected an integer port, got {value!r}")
    lo = 0 if allow_zero else 1
    if not lo <= value <= 65535:
        raise InvalidInputError(f"{name}: expected a port in {lo}..65535, got {value}")
    return value


def check_seconds(value: object, name: str, *, integer: bool = False, optional: bool = False) -> None:
    """A positive finite duration; ``integer`` demands an ``int`` (djitellopy's time-outs)."""
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name}: expected a number of seconds, got {value!r}")
    if integer and not isinstance(value, int):
        raise TypeError(f"{name}: djitellopy takes whole seconds (an int), got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise InvalidInputError(f"{name}: expected a positive finite number of seconds, got {value!r}")


def check_positive(value: object, name: str, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (≥ 0 with ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InvalidInputError(f"{name}: expected a finite number {'≥' if allow_zero else '>'} 0, got {value!r}")
    return v
