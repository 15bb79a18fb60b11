"""The blocks of the ``vatc verify`` report: a heading, a paragraph, a table.

Each renders itself as text (the terminal) and as Markdown (``--report``), so both say the
same thing; :mod:`.report` and :mod:`.certificate_report` build their sections from them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from vatc.text import text_table


def number(x: float | None, digits: int) -> str:
    """A figure of the report: ``digits`` significant digits, "–" for none, inf/nan as such."""
    if x is None:
        return "–"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{digits}g}"


def floor_digits(x: float, digits: int = 4) -> float:
    """``x`` cut (not rounded) to ``digits`` significant digits: a safe upper limit stays
    safe when printed."""
    if x <= 0 or not math.isfinite(x):
        return x
    scale = 10.0 ** (math.floor(math.log10(x)) - (digits - 1))
    return math.floor(x / scale) * scale


@dataclass(frozen=True)
class Heading:
    """A section heading (``level`` 1: the report's title)."""

    text: str
    level: int = 2

    def text_lines(self) -> list[str]:
        return ["", self.text]

    def markdown_lines(self) -> list[str]:
        return ["", "#" * self.level + " " + self.text, ""]


@dataclass(frozen=True)
class Paragraph:
    """A line of prose (one paragraph in Markdown)."""

    text: str

    def text_lines(self) -> list[str]:
        return [self.text]

    def markdown_lines(self) -> list[str]:
        return [self.text, ""]


@dataclass(frozen=True)
class Table:
    """A table of cells already formatted as text."""

    header: Sequence[str]
    rows: Sequence[Sequence[str]]

    def text_lines(self) -> list[str]:
        return text_table(self.header, self.rows, indent="  ")

    def markdown_lines(self) -> list[str]:
        header = [h or " " for h in self.header]
        lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
        for r in self.rows:
            lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in r) + " |")
        return [*lines, ""]


Block = Heading | Paragraph | Table
