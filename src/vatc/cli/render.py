"""What the commands print: metrics tables, aligned text tables, progress lines, JSON.

One rendering module for every command, so that the same idea looks the same everywhere:
JSON is always indented by two with non-finite numbers as ``null``; progress goes to stderr,
by default only when stderr is a terminal.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import click

from vatc.outputs import to_json
from vatc.simulation.metrics import EFFORT_KEYS, METRIC_KEYS, TAIL_KEYS
from vatc.text import pad
from vatc.text import text_table as _text_table

if TYPE_CHECKING:
    from vatc.scenarios import Scenario
    from vatc.simulation.results import SimulationResult

# label, unit of each metric, for the printed table
METRIC_LABELS = {
    "iae": ("IAE  ∫‖q̃‖dt", "rad·s"),
    "ise": ("ISE  ∫‖q̃‖²dt", "rad²·s"),
    "initial_error": ("initial ‖q̃(0)‖", "rad"),
    "max_error": ("max ‖q̃‖ (t ≥ 0, with q̃(0))", "rad"),
    "settling_time": ("settling ‖q̃‖ < 0.01 rad", "s"),
    "final_error": ("final ‖q̃‖", "rad"),
    "theta_settling_time": ("settling θ̂ within 1% of θ", "s"),
    "max_theta_error": ("max |θ̂ − θ|", ""),
    "tail_rms_error": ("last 20%: RMS ‖q̃‖", "rad"),
    "tail_max_error": ("last 20%: max ‖q̃‖", "rad"),
    "tail_max_theta_error": ("last 20%: max |θ̂ − θ|", ""),
    "max_abs_tau": ("max |τ{i}|", "N·m"),
    "rms_tau": ("RMS ‖τ‖", "N·m"),
    "tau_ise": ("∫‖τ‖²dt", "N²·m²·s"),
}
TABLE_KEYS = (*METRIC_KEYS, *TAIL_KEYS, *EFFORT_KEYS)


def echo_json(data: Mapping) -> None:
    """Print ``data`` as the one JSON shape of every command (indent 2, nan/inf → null)."""
    click.echo(to_json(data))


def run_json(
    law: str,
    metrics: Mapping,
    *,
    max_speed: float | None,
    diverged_at: float | None,
    divergence_reason: str = "",
    **extra: object,
) -> dict:
    """One run in the JSON of ``simulate``, ``compare`` and ``cosim``: its law, every metric
    of the table (tracking, tail, effort), max ‖q̇‖, whether and why it stopped early."""
    return {
        "law": law,
        "metrics": dict(metrics),
        "max_speed": max_speed,
        "diverged_at": diverged_at,
        "divergence_reason": divergence_reason,
        **extra,
    }


def scenario_json(scenario: Scenario, runs: Mapping[str, Mapping], **extra: object) -> dict:
    """The one JSON shape of the run commands: the scenario, its grid, then ``runs`` by label
    (``simulate``: one run, ``compare``: ``variant``, ``traditional`` [, ``sigma``],
    ``cosim``: ``cosim``), each as :func:`run_json`."""
    return {
        "scenario": scenario.name,
        "source": scenario.source,
        "horizon": scenario.horizon,
        "step": scenario.step,
        "gamma_bar": scenario.gamma_bar,
        **extra,
        "runs": dict(runs),
    }


def _fmt(value: float | None) -> str:
    if value is None:
        return "not settled"
    return f"{value:.6g}"


def metrics_table(columns: Mapping[str, Mapping]) -> str:
    """Metrics side by side: one row per metric of :data:`TABLE_KEYS` that the runs have (a
    per-joint metric such as max |τ_i| gives one row per joint), one column per run (``vatc
    simulate``, ``compare`` and ``cosim`` print their metrics with it)."""
    rows: list[tuple[str, list]] = []
    for key in TABLE_KEYS:
        if all(key not in m for m in columns.values()):
            continue
        label, unit = METRIC_LABELS[key]
        name = f"{label} [{unit}]" if unit else label
        values = [m.get(key) for m in columns.values()]
        joints = max((len(v) for v in values if isinstance(v, (list, tuple))), default=0)
        if not joints:
            rows.append((name, values))
        for i in range(joints):
            per_joint = [v[i] if isinstance(v, (list, tuple)) else None for v in values]
            rows.append((name.format(i=i + 1), per_joint))
    width = 2 + max((len(name) for name, _ in rows), default=0)  # len counts combining marks
    lines = [" " * width + "".join(f"{name:>16s}" for name in columns)]
    for name, values in rows:
        lines.append(pad(name, width) + "".join(f"{_fmt(v):>16s}" for v in values))
    return "\n".join(lines)


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain aligned table with a dashed rule under the header (:func:`vatc.text.text_table`)."""
    return "\n".join(_text_table(header, rows))


class Progress:
    """Progress on stderr, the one reporter of every command.

    ``enabled=None`` means: only when stderr is a terminal (``--progress/--no-progress``
    override it). Call it with ``(t, horizon)`` for a run's percentage, or with a message for
    a stage line; messages containing ``"boxes,"`` are live counters, overwritten in place on
    a terminal; elsewhere (``--progress`` into a file or pipe) one is printed as a line when
    nothing was for :data:`QUIET_FOR` seconds, so a long search is never silent.
    """

    #: s without a line after which a live counter is printed as one (not on a terminal)
    QUIET_FOR = 10.0

    def __init__(self, enabled: bool | None, label: str) -> None:
        self.tty = sys.stderr.isatty()
        self.enabled = self.tty if enabled is None else enabled
        self.label = label
        self._percent = -1
        self._last = time.monotonic()  # the last line written (a counter waits from here)
        self._live = False

    def __call__(self, t: float | str, horizon: float | None = None) -> None:
        if not self.enabled:
            return
        if isinstance(t, str):
            self._message(t)
            return
        percent = int(100 * t / horizon) if horizon else 100
        if percent != self._percent:
            self._percent = percent
            self._live = True
            click.echo(f"\r{self.label}: t = {t:7.3f} s ({percent:3d}%)", err=True, nl=False)

    def _message(self, message: str) -> None:
        now = time.monotonic()
        if "boxes," in message:
            if self.tty and now - self._last > 0.1:
                self._last = now
                sys.stderr.write("\r\033[K" + message[:120])
                sys.stderr.flush()
                self._live = True
            elif not self.tty and now - self._last > self.QUIET_FOR:
                self._last = now
                sys.stderr.write(f"{self.label}: {message}\n")
                sys.stderr.flush()
            return
        self._clear()
        self._last = now
        sys.stderr.write(f"{self.label}: {message}\n")
        sys.stderr.flush()

    def _clear(self) -> None:
        if self._live:
            sys.stderr.write("\r\033[K" if self.tty else "\n")
            self._live = False

    def done(self) -> None:
        """End a live line (percentage or counter)."""
        if self.enabled:
            self._clear()


def max_speed_line(result: SimulationResult, gamma_bar: float) -> str:
    """max ‖q̇‖ of one run against γ̄ of A2."""
    return f"max ‖q̇‖ along the run: {result.max_speed():.4g} rad/s (γ̄ = {gamma_bar:g})"
