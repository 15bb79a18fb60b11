"""The paper's Fig. 2 (tracking error per joint) and Fig. 3 (parameter estimate) as PNG.

matplotlib is the optional extra ``plot``; without it the functions raise
:class:`VatcInputError` (one line, exit 2 at the CLI).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from vatc.errors import VatcInputError
from vatc.outputs import atomic_path, output_dir, output_folder, safe_file_name
from vatc.simulation.metrics import ERROR_BAND, THETA_BAND
from vatc.simulation.results import SimulationResult

if TYPE_CHECKING:  # matplotlib is the optional extra ``plot``
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# one colour and line style per law, so the figures read the same in grey print
STYLES = {
    "variant": {"color": "tab:blue", "linestyle": "-"},
    "traditional": {"color": "tab:red", "linestyle": "--"},
    "sigma": {"color": "tab:green", "linestyle": "-."},
}


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend (files only); the one-line error without it."""
    try:
        import matplotlib

        matplotlib.use("Agg")  # files only, no display needed
        import matplotlib.pyplot as plt
    except ImportError:
        raise VatcInputError(
            "--plot", "matplotlib installed (pip install 'vatc[plot]')", "not installed"
        ) from None
    return plt


def require_matplotlib() -> None:
    """Raise the one-line error now if matplotlib (extra ``plot``) is missing."""
    pyplot()


def _lines(
    ax: Axes,
    runs: Mapping[str, SimulationResult],
    values: Callable[[SimulationResult], np.ndarray],
    *,
    log: bool = False,
    **kw: Any,
) -> None:
    """One line per law on ``ax``: ``values(run)`` against time, in the law's style; on a log
    axis floored at 1e-12 (an exact zero still shows)."""
    for label, run in runs.items():
        y = values(run)
        draw = ax.semilogy if log else ax.plot
        draw(run.time, np.maximum(y, 1e-12) if log else y, label=label, **kw, **_style(label))


def _column(trace: str, i: int) -> Callable[[SimulationResult], np.ndarray]:
    """Column ``i`` of a run's ``trace`` (e.g. q̃_i, θ̂_j)."""
    return lambda run: getattr(run, trace)[:, i]


def _relative_error(j: int, true: float) -> Callable[[SimulationResult], np.ndarray]:
    """|θ̂_j − θ_j| / |θ_j| along a run (absolute where θ_j = 0)."""
    return lambda run: np.abs(run.theta_hat[:, j] - true) / (abs(true) or 1.0)


def _style(label: str) -> dict:
    return STYLES.get(label, {})


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Save ``fig`` as PNG atomically (:func:`vatc.outputs.atomic_path`) and close it: every
    figure vatc writes (Fig. 2/3 here, the sweep report's) goes through this."""
    out = Path(path)
    try:
        with atomic_path(out, suffix=".tmp.png") as tmp:
            fig.savefig(tmp, dpi=130, format="png")
    finally:
        pyplot().close(fig)
    return out


def _finish(fig: Figure, title: str, path: str | os.PathLike) -> Path:
    """Title, layout, then :func:`save_figure`."""
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def figure_tracking_error(
    runs: Mapping[str, SimulationResult], path: str | os.PathLike, title: str = ""
) -> Path:
    """Fig. 2: q̃_i(t) of every joint for every law, plus ‖q̃‖ on a log scale."""
    plt = pyplot()
    first = next(iter(runs.values()))
    n = first.e.shape[1]
    fig, axes = plt.subplots(n + 1, 1, figsize=(8, 2.4 * (n + 1)), sharex=True)
    for i in range(n):
        ax = axes[i]
        _lines(ax, runs, _column("e", i), linewidth=1.3)
        ax.axhline(0.0, color="0.6", linewidth=0.6)
        ax.set_ylabel(f"q̃{i + 1} [rad]")
        ax.grid(True, alpha=0.3)
    ax = axes[n]
    _lines(ax, runs, lambda run: np.linalg.norm(run.e, axis=1), log=True, linewidth=1.3)
    ax.axhline(ERROR_BAND, color="0.4", linewidth=0.8, linestyle=":", label="0.01 rad band")
    ax.set_ylabel("‖q̃‖ [rad]")
    ax.set_xlabel("t [s]")
    ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(loc="best")
    ax.legend(loc="best")
    return _finish(fig, title or f"Tracking error, {first.scenario_name}", path)


def figure_parameter_estimate(
    runs: Mapping[str, SimulationResult], path: str | os.PathLike, title: str = ""
) -> Path:
    """Fig. 3: θ̂_j(t) for every law against the true θ_j, and the relative error (log)."""
    plt = pyplot()
    first = next(iter(runs.values()))
    l = first.theta_hat.shape[1]
    names = first.theta_names or tuple(f"θ{j + 1}" for j in range(l))
    fig, axes = plt.subplots(2 * l, 1, figsize=(8, 5.6 * l), sharex=True, squeeze=False)
    for j in range(l):
        ax, ax_rel = axes[2 * j, 0], axes[2 * j + 1, 0]
        true = first.theta[j]
        _lines(ax, runs, _column("theta_hat", j), linewidth=1.3)
        _lines(ax_rel, runs, _relative_error(j, true), log=True)
        ax.axhline(true, color="k", linewidth=1.0, label=f"true {names[j]} = {true:g}")
        ax.set_ylabel(f"estimate of {names[j]}")
        ax.legend(loc="best")
        ax_rel.axhline(THETA_BAND, color="0.4", linewidth=0.8, linestyle=":", label="1% band")
        ax_rel.set_ylabel(f"|θ̂ − θ| / θ  ({names[j]})")
        ax_rel.legend(loc="best")
        for a in (ax, ax_rel):
            a.grid(True, which="both", alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    return _finish(fig, title or f"Parameter estimate, {first.scenario_name}", path)


def write_figures(
    runs: Mapping[str, SimulationResult], out_dir: str | os.PathLike, prefix: str = ""
) -> list[Path]:
    """Both figures into ``out_dir`` (created if needed): fig2/fig3 PNGs.

    The file names start with ``prefix`` or the scenario's name made safe as a file name
    (:func:`vatc.outputs.safe_file_name`): nothing is written outside ``out_dir``.
    """
    pyplot()  # fail before creating anything when matplotlib is missing
    paths = figure_paths(next(iter(runs.values())).scenario_name, out_dir, prefix)
    return [
        figure_tracking_error(runs, paths[0]),
        figure_parameter_estimate(runs, paths[1]),
    ]


def figure_paths(name: str, out_dir: str | os.PathLike, prefix: str = "") -> list[Path]:
    """The two figure paths of :func:`write_figures` for scenario ``name``, checked as
    ``--plot`` outputs (the folder is created; a figure name that is a folder, or a folder
    that cannot be written in, is one line; call it before the runs)."""
    folder = output_dir("--plot", out_dir)
    stem = safe_file_name(prefix or name, "vatc")
    paths = [
        folder / f"{stem}-fig2-tracking-error.png",
        folder / f"{stem}-fig3-parameter-estimate.png",
    ]
    for path in paths:
        output_folder("--plot", path)
    return paths
