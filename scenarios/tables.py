"""Markdown tables: the one writer every experiment's table, report and printout use."""

from __future__ import annotations


def markdown_table(header, rows) -> str:
    """A Markdown table with aligned columns; cells are converted with ``str``."""
    rows = [[str(c) for c in r] for r in rows]
    header = [str(h) for h in header]
    width = [max(len(c) for c in col) for col in zip(header, *rows, strict=True)]

    def line(cells):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, width, strict=True)) + " |"

    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in width) + "|", *map(line, rows)])
