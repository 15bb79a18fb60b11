"""Plain-text layout shared by every printed table: widths as a terminal shows them."""

from __future__ import annotations

import unicodedata
from collections.abc import Sequence


def display_width(text: str) -> int:
    """Columns ``text`` takes on a terminal (combining marks such as the tilde of q̃ or the
    dot of q̇ take none)."""
    return sum(0 if unicodedata.combining(ch) else 1 for ch in text)


def pad(text: str, width: int) -> str:
    """``text`` left-justified to ``width`` displayed columns."""
    return text + " " * max(0, width - display_width(text))


def text_table(
    header: Sequence[object], rows: Sequence[Sequence[object]], indent: str = ""
) -> list[str]:
    """An aligned table (columns two spaces apart, a dashed rule under the header), as lines."""
    cells = [[str(c) for c in row] for row in [header, *rows]]
    widths = [max(display_width(r[k]) for r in cells) for k in range(len(cells[0]))]
    lines = [indent + "  ".join(pad(c, w) for c, w in zip(r, widths, strict=False)).rstrip()
             for r in cells]  # fmt: skip
    lines.insert(1, indent + "  ".join("-" * w for w in widths))
    return lines
