"""Markdown tables: the one writer every experiment's table, report and printout use."""

from __future__ import annotations


def markdown_table(header, rows, align: bool = True) -> str:
    """A Markdown table; cells are converted with ``str``. ``align`` pads the columns to a common
    width (for tables read as text); ``False`` leaves them unpadded (for long prose cells, e.g. the
    file-format reference)."""
    rows = [[str(c) for c in r] for r in rows]
    header = [str(h) for h in header]
    if align:
        width = [max(len(c) for c in col) for col in zip(header, *rows, strict=True)]
    else:
        width = [1] * len(header)

    def line(cells):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, width, strict=True)) + " |"

    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in width) + "|", *map(line, rows)])
