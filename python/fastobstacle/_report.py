"""The one table formatter and the one JSON writer of the command line and the ``eval`` modules.

- :func:`format_table` — rows of cells under a header, as aligned plain text or as a markdown table, with an
  optional footer (a note printed under the table).
- :func:`write_json` — a report to a ``.json`` file (parent folders made; NaN and ±inf become ``null``; numpy
  scalars and arrays, paths and tuples become JSON), and :func:`json_line` for one ``.jsonl`` record.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path, PurePath
from typing import Any

import numpy as np


def _cell(v: Any) -> str:
    return "—" if v is None else str(v)


def format_table(header: Sequence[str], rows: Sequence[Sequence[Any]], *, align: str | None = None,
                 markdown: bool = False, footer: str | None = None) -> str:
    """``header`` and ``rows`` (cells already formatted; ``None`` prints as "—") as a table.

    ``align``: one character per column, ``<`` (left) or ``>`` (right); default: the first column left, the
    others right. ``markdown``: a ``| a | b |`` table with its ``|---|`` rule; otherwise plain columns padded to
    their widest cell and separated by one space. ``footer``: a line (or lines) under the table."""
    n = len(header)
    align = align or ("<" + ">" * (n - 1))
    if len(align) != n or set(align) - {"<", ">"}:
        raise ValueError(f"align: expected {n} characters of '<' or '>', got {align!r}")
    cells = [[_cell(v) for v in row] for row in rows]
    for row in cells:
        if len(row) != n:
            raise ValueError(f"rows: every row needs {n} cells, got {len(row)}: {row!r}")
    if markdown:
        lines = ["| " + " | ".join(header) + " |",
                 "|" + "|".join("---:" if a == ">" else "---" for a in align) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in cells]
    else:
        widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, h in enumerate(header)]
        fmt = lambda row: " ".join(f"{c:{a}{w}}" for c, a, w in zip(row, align, widths)).rstrip()  # noqa: E731
        lines = [fmt(header)] + [fmt(r) for r in cells]
    if footer:
        lines += ["", footer]
    return "\n".join(lines)


def to_json(v: Any) -> Any:
    """``v`` as plain JSON values: NaN and ±inf → ``None``, numpy → Python, paths → str, tuples → lists."""
    if isinstance(v, dict):
        return {str(k): to_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [to_json(x) for x in v]
    if isinstance(v, np.ndarray):
        return to_json(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, PurePath):
        return str(v)
    return v


def json_line(record: Any) -> str:
    """One ``.jsonl`` line (with its newline)."""
    return json.dumps(to_json(record), default=str) + "\n"


def write_json(path: str | Path, report: Any) -> Path:
    """Writes ``report`` to ``path`` (parents made), indented, NaN as ``null``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_json(report), indent=2, default=str) + "\n", encoding="utf-8")
    return path
