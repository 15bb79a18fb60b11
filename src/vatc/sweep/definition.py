"""A sweep as data: its grid axes, random draws, run options and report (a loaded spec).

:func:`vatc.sweep.spec.load_spec` reads a spec file into a :class:`SweepSpec`;
:mod:`vatc.sweep.points` expands one into points. This module imports neither, so that the
loader can check a spec's first points without an import cycle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from vatc.sweep.options import RunOptions


@dataclass(frozen=True)
class Axis:
    """One grid axis: a key and its values (in order). An axis of ``cases`` has the cases'
    labels as values, and each case's (dotted key, value) settings; its key names the
    column only."""

    key: str
    values: tuple
    label: str = ""
    cases: tuple[tuple[tuple[str, object], ...], ...] = ()

    def settings(self, value: object) -> list[tuple[str, object]]:
        """The (dotted key, value) settings this axis makes at one of its values."""
        if not self.cases:
            return [(self.key, value)]
        return list(self.cases[self.values.index(value)])


@dataclass(frozen=True)
class Draw:
    """One random key: drawn from ``distribution`` with ``params``; ``relative`` multiplies the
    base value."""

    key: str
    distribution: str
    params: tuple[float, float]
    relative: bool = False
    label: str = ""


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring)."""

    name: str
    description: str
    scenario: str
    base: Mapping  # the base scenario's raw table
    settings: tuple[tuple[str, object], ...]
    axes: tuple[Axis, ...]
    draws: tuple[Draw, ...]
    samples: int
    seed: int
    run: RunOptions
    report: Mapping = field(default_factory=dict)
    source: str = ""
    text: str = ""

    @property
    def size(self) -> int:
        """The number of points: the grid's size times the samples per grid point."""
        return math.prod(len(a.values) for a in self.axes) * max(self.samples, 1)

    @property
    def keys(self) -> list[str]:
        """The varied keys, grid axes first, then the draws."""
        return [a.key for a in self.axes] + [d.key for d in self.draws]

    def laws(self) -> list[str]:
        """The laws each point runs (simulate, compare, cosim); ``[]`` for verify."""
        return list(self.run.laws)

    def metric_columns(self) -> list[str]:
        """The metric columns of a result row, ``<law>.<metric>`` or the verify metrics."""
        return self.run.metric_columns()
