"""The one Markdown table writer every report uses (evaluator, replay, claims, compare).

Two looks, both plain GitHub Markdown:
- `table(header, rows)`: `| a | b |` under `|---|---|`, for files read on GitHub;
- `table(header, rows, aligned=True)`: cells padded to their column's width and right-aligned
  (`---:`), for tables also read in a terminal (the evaluator's risk table).
"""
from __future__ import annotations

from typing import Iterable, List, Sequence


def table(header: Sequence[object], rows: Iterable[Sequence[object]], aligned: bool = False) -> List[str]:
    """The table's lines (no trailing newline). Every cell is str()-ed; a row must have one cell per
    header column (a short or long row raises ValueError: a silently shifted column misleads)."""
    head = [str(h) for h in header]
    body = [[str(c) for c in row] for row in rows]
    for k, cells in enumerate(body):
        if len(cells) != len(head):
            raise ValueError(f"row {k} has {len(cells)} cells, the header {len(head)}: {cells!r}")
    if not aligned:
        return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + \
            ["| " + " | ".join(cells) + " |" for cells in body]
    widths = [max([len(h)] + [len(cells[i]) for cells in body]) for i, h in enumerate(head)]

    def line(cells):
        return "| " + " | ".join(c.rjust(w) for c, w in zip(cells, widths)) + " |"

    return [line(head), "|" + "|".join("-" * (w + 1) + ":" for w in widths) + "|"] + [line(c) for c in body]
