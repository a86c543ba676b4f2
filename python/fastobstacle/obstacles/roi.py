"""The region of interest (the UAV's forward path) and the ROI-thresholding kernel."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from fastobstacle import _core
from fastobstacle._validate import as_2d
from fastobstacle._core import InvalidInputError


@dataclass(frozen=True)
class Roi:
    """A rectangle of the grid, given in cells or as fractions of the grid.

    Rows ``top..bottom`` and columns ``left..right`` are half-open. In cells they are indices; as fractions
    they are multiplied by the grid's height and width and rounded to the nearest cell boundary.
    Build one with :meth:`cells` or :meth:`fractions`.
    """

    top: float
    bottom: float
    left: float
    right: float
    unit: Literal["cells", "fraction"] = "cells"

    @classmethod
    def cells(cls, row_start: int, row_stop: int, col_start: int, col_stop: int) -> Roi:
        """Rows ``row_start..row_stop`` and columns ``col_start..col_stop`` (stops excluded)."""
        return cls(row_start, row_stop, col_start, col_stop, "cells")

    @classmethod
    def fractions(cls, top: float, bottom: float, left: float, right: float) -> Roi:
        """Edges as fractions of the grid height (top, bottom) and width (left, right), in [0, 1]."""
        return cls(top, bottom, left, right, "fraction")

    def __post_init__(self) -> None:
        if self.unit not in ("cells", "fraction"):
            raise InvalidInputError(f"roi.unit: expected 'cells' or 'fraction', got {self.unit!r}")
        for name in ("top", "bottom", "left", "right"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise TypeError(f"roi.{name}: expected a number, got {v!r}")
            if not np.isfinite(v) or v < 0:
                raise InvalidInputError(f"roi.{name}: must be finite and ≥ 0, got {v}")
            if self.unit == "cells" and float(v) != int(v):
                raise InvalidInputError(f"roi.{name}: cell indices must be integers, got {v}")
            if self.unit == "fraction" and v > 1:
                raise InvalidInputError(f"roi.{name}: fractions must be in [0, 1], got {v}")
        if self.bottom <= self.top or self.right <= self.left:
            raise InvalidInputError(f"roi: is empty (rows {self.top}..{self.bottom}, cols {self.left}..{self.right})")

    def resolve(self, grid_shape: tuple[int, int]) -> tuple[int, int, int, int]:
        """``(row_start, row_stop, col_start, col_stop)`` in cells of a grid of ``grid_shape``; checks the fit."""
        rows, cols = grid_shape
        if self.unit == "cells":
            box = (int(self.top), int(self.bottom), int(self.left), int(self.right))
        else:
            box = (round(self.top * rows), round(self.bottom * rows), round(self.left * cols), round(self.right * cols))
        r0, r1, c0, c1 = box
        if r1 <= r0 or c1 <= c0:
            raise InvalidInputError(f"roi: {self} covers no cell of a {rows}×{cols} grid")
        if r1 > rows or c1 > cols:
            raise InvalidInputError(f"roi: rows {r0}..{r1}, cols {c0}..{c1} reach outside the {rows}×{cols} grid")
        return box


def roi_fraction(mask: np.ndarray, roi: Roi | tuple[int, int, int, int]) -> float:
    """Share of the ROI's cells that are set in ``mask`` (bool or uint8, non-zero = set), in [0, 1].

    ``roi`` is a :class:`Roi` or a tuple ``(row_start, row_stop, col_start, col_stop)`` in cells.
    """
    arr = as_2d(mask, "mask", (np.bool_, np.uint8))
    if arr.dtype == np.bool_:
        arr = arr.view(np.uint8)  # same bytes, no copy
    if not isinstance(roi, Roi):
        try:
            roi = Roi.cells(*roi)
        except TypeError:
            raise TypeError(f"roi: expected a Roi or (row_start, row_stop, col_start, col_stop), got {roi!r}") from None
    return _core.roi_fraction(arr, roi.resolve(arr.shape))
