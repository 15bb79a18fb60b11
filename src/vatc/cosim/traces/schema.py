"""What a run's traces are: every entity path, its style and its view, in one table.

Change a series, a legend, a colour or a view's title here, and the blueprint, the static
styles and the sends all follow (:mod:`vatc.cosim.traces.recording` sends what
:func:`run_series` lists, :func:`blueprint` shows what :data:`VIEWS` lists).

A run's entity paths are ``P/<view>/<leaf>``: ``P`` is the run's label (empty for one run,
``variant`` / ``traditional`` for ``vatc compare --cosim``), ``<view>`` the :class:`View`
whose time-series panel shows it (origin ``P/<view>``), ``<leaf>`` the :class:`Series`.

=========================  =====================================================
``P/joint{i}/q``           q_i, beside ``P/joint{i}/q_ref`` (the reference q_d,i)
``P/error/e{i}``           q̃_i = q_i − q_d,i
``P/torque/tau{i}``        τ_i of (11)
``P/theta/theta_hat{j}``   θ̂_j of (12), beside ``P/theta/theta{j}`` (the true θ_j)
``P/filtered/s{i}``        s_i = q̃̇_i + α q̃_i, the filtered error of the control law (11)
``P/lyapunov/V``           V of (24), halved form, with the plant's true parameters, beside
                           ``P/lyapunov/bound``: W(t) of the invariance check (V ≤ W where
                           the proof holds; :mod:`vatc.cosim.bound`)
``P/lyapunov_log/log10_V`` log₁₀ V, beside ``P/lyapunov_log/log10_W`` (log₁₀ W): V and W
                           span decades, the linear panel shows only the transient
``P/lyapunov_rate/V_dot``  V̇ over each step, (V(t_k) − V(t_{k−1}))/H (from t_1 on)
``P/lambda/lambda``        λ(t) of (12)
``P/speed/dq_norm``        ‖q̇‖, beside ``P/speed/gamma_bar`` (the bound γ̄ of A2)
``P/arm/links``            the arm (line strip base → joint 1 → … → tip)
``P/arm/reference``        the reference pose q_d (a grey ghost)
``P/arm/base``             the arm's base (a point)
``P/arm/joints``           a URDF arm's joint origins (3D points; its links and ghost
                           are 3D line strips, its body frames ``P/arm/frames`` axes)
``P/arm/robot/...``        a URDF arm's own meshes (rerun's URDF loader), moving with q
``P/events``               why the run stopped, if it stopped early (a text-log view)
=========================  =====================================================

The timeline is ``sim_time`` (simulated seconds). Every time-series entity has one row per
communication point.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # rerun is imported lazily at run time (its import is slow)
    import rerun.blueprint as rrb

    from vatc.cosim.master import CosimResult

TIMELINE = "sim_time"

# -- styles ---------------------------------------------------------------------------------
PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
]
GREY = (150, 150, 150)  # the reference lines: q_d, the true θ, W, γ̄
GHOST = (200, 200, 200, 90)  # the arm at q_d
LINKS = (240, 240, 240)  # the arm at q
BASE = (214, 39, 40)  # the arm's base point
JOINTS = (255, 127, 14)  # a URDF arm's joint origins
AXES = [(214, 39, 40), (44, 160, 44), (31, 119, 180)]  # body frames: x red, y green, z blue
RUN_SHIFT = 3  # palette entries between runs (the overlays tell the laws apart)


def colour(i: int) -> tuple[int, int, int]:
    return PALETTE[i % len(PALETTE)]


def sim_time_ns(t: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """Sim time as whole nanoseconds: rerun truncates float seconds (1.025 s became 1.024999999)."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def entity(prefix: str, *parts: str) -> str:
    """``/prefix/part/...`` (no prefix for a single run)."""
    return "/" + "/".join(p for p in (prefix, *parts) if p)


# -- views ----------------------------------------------------------------------------------
#: where a panel's legend sits (rerun's ``Corner2D``): the corner its curves leave empty
TOP_RIGHT, BOTTOM_RIGHT = "RightTop", "RightBottom"


@dataclass(frozen=True)
class View:
    """A time-series panel of one run, showing the entities under ``P/<key>``.

    ``beside_arm``: in the first screen beside the arm (else in the panels on its right, in
    the order of :data:`VIEWS`); ``overlay``: the title of the "both laws" panel that shows
    this quantity of every run on the same axes (None: no such panel); ``per_joint``: one
    series per joint (a taller panel, so that an arm's every legend entry fits);
    ``legend``: the corner of the legend, where the curves usually leave room; ``short``: the
    title in the narrower columns of several runs, after the run's label (None: ``title``).
    """

    key: str
    title: str
    beside_arm: bool = False
    overlay: str | None = None
    per_joint: bool = False
    legend: str = TOP_RIGHT
    short: str | None = None

    def named(self, prefix: str) -> str:
        """The panel's title: ``title``, or ``<prefix>: short`` in a run of several."""
        return f"{prefix}: {self.short or self.title}" if prefix else self.title

    def origin(self, prefix: str) -> str:
        return entity(prefix, self.key)


def joint_view(i: int) -> View:
    """q_i beside q_d,i (1-based i, as the paper numbers the joints)."""
    return View(f"joint{i}", f"q{i} vs q_d{i} (rad)")


ARM = "arm"  # the arm's own view (2D or 3D): P/arm/...
EVENTS = "events"  # the text log of why a run stopped: P/events
ERROR = View("error", "q̃ = q − q_d (rad)", overlay="q̃ (rad), both laws", per_joint=True,
             short="q̃ (rad)")  # fmt: skip
FILTERED = View("filtered", "filtered error s", per_joint=True, short="s")
TORQUE = View("torque", "τ (N·m)", overlay="τ (N·m), both laws", per_joint=True)
LAMBDA = View("lambda", "λ(t)")
SPEED = View("speed", "‖q̇‖ and γ̄ (rad/s)", legend=BOTTOM_RIGHT, short="‖q̇‖, γ̄")
LYAPUNOV_RATE = View("lyapunov_rate", "V̇ (per step)", legend=BOTTOM_RIGHT)
# θ_hat, not θ̂: the viewer's font draws no combining circumflex
THETA = View("theta", "θ_hat vs true θ", beside_arm=True, overlay="θ_hat, both laws",
             legend=BOTTOM_RIGHT, short="θ_hat, θ")  # fmt: skip
#: V and W span decades (the paper: V(0) = 762, V(10 s) below 0.01): on a log scale
#: beside the arm, and linear (the transient) with the other panels
LYAPUNOV_LOG = View("lyapunov_log", "log₁₀ V and log₁₀ W", beside_arm=True,
                    overlay="log₁₀ V and W, both laws", short="log₁₀ V, W")  # fmt: skip
LYAPUNOV = View("lyapunov", "V of (24), halved, and W", overlay="V and W, both laws",
                short="V, W")  # fmt: skip
#: after the joints' views (one per joint), in this order
VIEWS = (ERROR, FILTERED, TORQUE, LAMBDA, SPEED, LYAPUNOV, LYAPUNOV_RATE, THETA, LYAPUNOV_LOG)
#: the λ panel of a run whose λ is identically zero (the traditional law)
NO_LAMBDA = View("lambda", "λ ≡ 0 (traditional law)", short="λ ≡ 0")


def run_views_of(n: int) -> list[View]:
    """Every time-series view of one run of an n-joint arm."""
    return [*(joint_view(i) for i in range(1, n + 1)), *VIEWS]


# -- series ---------------------------------------------------------------------------------
Values = Callable[["CosimResult"], np.ndarray]


@dataclass(frozen=True)
class Series:
    """One scalar time series of a run: ``P/<view.key>/<leaf>``.

    ``legend`` may hold ``{tag}`` (the run's label and a space, empty for one run: the
    overlays tell the laws apart by it); ``shade``: the palette entry (shifted per run by
    :data:`RUN_SHIFT`), None for :data:`GREY`; ``values``: the rows of a result, None for a
    series the recording derives itself across chunks (W and V̇, :mod:`vatc.cosim.bound`).
    """

    view: View
    leaf: str
    legend: str
    shade: int | None
    width: float = 1.5
    values: Values | None = None

    def path(self, prefix: str) -> str:
        return entity(prefix, self.view.key, self.leaf)

    def colour(self, run: int) -> tuple[int, int, int]:
        return GREY if self.shade is None else colour(self.shade + RUN_SHIFT * run)


def _column(name: str, k: int) -> Values:
    return lambda r: getattr(r, name)[:, k]


def _field(name: str) -> Values:
    return lambda r: getattr(r, name)


def _constant(value: float) -> Values:
    return lambda r: np.full(len(r.time), value)


def _true_theta(k: int) -> Values:
    return lambda r: np.full(len(r.time), r.theta[k])


#: W(t), derived across chunks; ``{bound}``: which W (:attr:`vatc.cosim.bound.BoundTerms.label`)
BOUND = Series(LYAPUNOV, "bound", "{tag}W: {bound}", None)
LOG_BOUND = Series(LYAPUNOV_LOG, "log10_W", "{tag}log₁₀ W: {bound}", None)
V_DOT = Series(LYAPUNOV_RATE, "V_dot", "{tag}V̇", 4)  # derived from V across chunks


def log10(values: np.ndarray) -> np.ndarray:
    """log₁₀ of V or W; NaN (a gap in the plot) where the value is not positive."""
    values = np.asarray(values, dtype=float)
    out = np.full(values.shape, np.nan)
    np.log10(values, out=out, where=values > 0)
    return out


def run_series(n: int, unknown: Sequence[str], gamma_bar: float | None) -> list[Series]:
    """Every time series of one run: an n-joint arm, the unknown parameters θ (their names),
    and the bound γ̄ of A2 if the scenario has one."""
    series: list[Series] = []
    for k in range(n):
        i = k + 1
        series += [
            Series(joint_view(i), "q", f"q{i}", k, 2.0, _column("q", k)),
            Series(joint_view(i), "q_ref", f"q_d{i}", None, 1.5, _column("q_ref", k)),
            Series(ERROR, f"e{i}", f"{{tag}}q̃{i}", k, 1.5, _column("e", k)),
            Series(FILTERED, f"s{i}", f"{{tag}}s{i}", k, 1.5, _column("s", k)),
            Series(TORQUE, f"tau{i}", f"{{tag}}τ{i}", k, 1.5, _column("tau", k)),
        ]
    for k, pname in enumerate(unknown):
        j = k + 1
        series += [
            Series(THETA, f"theta_hat{j}", f"{{tag}}θ_hat{j} ({pname})", k, 2.0,
                   _column("theta_hat", k)),
            Series(THETA, f"theta{j}", f"θ{j} = {pname} (true)", None, 1.5, _true_theta(k)),
        ]  # fmt: skip
    series += [
        Series(LYAPUNOV, "V", "{tag}V", 4, 1.5, _field("V")),
        BOUND,
        Series(LYAPUNOV_LOG, "log10_V", "{tag}log₁₀ V", 4, 1.5, lambda r: log10(r.V)),
        LOG_BOUND,
        V_DOT,
        Series(LAMBDA, "lambda", "{tag}λ", 2, 1.5, _field("lam")),
        Series(SPEED, "dq_norm", "{tag}‖q̇‖", 0, 1.5, _field("dq_norm")),
    ]
    if gamma_bar is not None:
        series.append(Series(SPEED, "gamma_bar", "γ̄ (A2)", None, 1.5, _constant(gamma_bar)))
    return series


# -- the blueprint --------------------------------------------------------------------------
#: the 2D view's visible bounds: (x_min, x_max), (y_min, y_max) in metres (screen coordinates)
Bounds = tuple[tuple[float, float], tuple[float, float]]
TIME_MARGIN = 0.06  # of the horizon, right of the last row: the axis' last label is not cut


def run_views(
    prefix: str,
    n: int,
    reach: float,
    spatial: bool = False,
    *,
    bounds: Bounds | None = None,
    horizon: float | None = None,
    lambda_zero: bool = False,
) -> tuple[rrb.Spatial2DView | rrb.Spatial3DView, list[rrb.TimeSeriesView], list[rrb.View]]:
    """The views of one run: the arm, the panels beside it (θ̂ vs θ, log₁₀ V and W), and the
    others (q vs q_d per joint, q̃, s, τ, λ, ‖q̇‖, V, V̇, then the events' text log), as
    :func:`run_views_of` lists them.

    ``bounds``: what the 2D view shows (the square of half-width 1.15 ``reach`` if None);
    ``spatial``: the arm in a 3D view (a URDF arm) instead of the 2D one; ``horizon``: the
    time axis' range, from 0 to a little beyond it (rerun's own fit cuts the last label);
    ``lambda_zero``: the run's λ is identically zero (its λ panel says so in its title).
    """
    import rerun.blueprint as rrb

    arm_title = f"{prefix}: arm" if prefix else "arm (ghost: q_d)"
    arm: rrb.Spatial2DView | rrb.Spatial3DView
    if spatial:
        arm = rrb.Spatial3DView(origin=entity(prefix, ARM), name=arm_title)
    else:
        r = 1.15 * reach
        (x, y) = bounds if bounds is not None else ((-r, r), (-r, r))
        arm = rrb.Spatial2DView(
            origin=entity(prefix, ARM),
            name=arm_title,
            visual_bounds=rrb.VisualBounds2D(x_range=list(x), y_range=list(y)),
        )
    axis = _time_axis(horizon)
    beside: list[rrb.TimeSeriesView] = []
    others: list[rrb.View] = []
    for view in run_views_of(n):
        panel = rrb.TimeSeriesView(
            origin=view.origin(prefix),
            name=(NO_LAMBDA if view is LAMBDA and lambda_zero else view).named(prefix),
            plot_legend=rrb.PlotLegend(view.legend),
            axis_x=axis,
        )
        (beside if view.beside_arm else others).append(panel)
    events = "events (why a run stopped)"
    others.append(
        rrb.TextLogView(
            origin=entity(prefix, EVENTS), name=f"{prefix}: events" if prefix else events
        )
    )
    return arm, beside, others


def _time_axis(horizon: float | None) -> rrb.TimeAxis | None:
    """The time axis from 0 to a little beyond ``horizon`` (None: rerun's own fit)."""
    if horizon is None:
        return None
    import rerun as rr
    import rerun.blueprint as rrb

    start = rr.TimeRangeBoundary.absolute(seconds=0.0)
    end = rr.TimeRangeBoundary.absolute(seconds=(1 + TIME_MARGIN) * horizon)
    return rrb.TimeAxis(view_range=rr.TimeRange(start=start, end=end))


def _layout(
    prefix: str,
    n: int,
    reach: float,
    spatial: bool,
    single: bool,
    bounds: Bounds | None,
    horizon: float | None,
    lambda_zero: bool,
) -> rrb.Container:
    """One run's column: the arm with θ̂ and log₁₀ V beside it, then the joints' q panels (two
    a row), the per-joint panels (q̃, s, τ) in a row tall enough for n legend entries, the
    others two a row, and the events' text log in a thin strip."""
    import rerun.blueprint as rrb

    arm, beside, others = run_views(
        prefix, n, reach, spatial, bounds=bounds, horizon=horizon, lambda_zero=lambda_zero
    )
    *panels, events = others
    joints, rest = panels[:n], zip(panels[n:], [v for v in VIEWS if not v.beside_arm], strict=True)
    per_joint: list[rrb.View] = []
    single_rows: list[rrb.View] = []
    for panel, view in rest:
        (per_joint if view.per_joint else single_rows).append(panel)
    joint_rows = -(-n // 2)
    tall = max(1.0, (n + 3) / 4.5)  # n legend entries of about 25 px, in rows of about 115 px
    right = [rrb.Grid(*joints, grid_columns=2), rrb.Horizontal(*per_joint),
             rrb.Grid(*single_rows, grid_columns=2)]  # fmt: skip
    shares = [joint_rows, tall, 2.0]
    if single:
        left = rrb.Vertical(arm, *beside, events, row_shares=[2.0, 1.0, 1.3, 0.4])
        return rrb.Horizontal(left, rrb.Vertical(*right, row_shares=shares),
                              column_shares=[2, 3])  # fmt: skip
    top = rrb.Horizontal(arm, *beside, column_shares=[1.0, 1.25, 1.6])  # W's legend is long
    return rrb.Vertical(top, *right, events, row_shares=[2.0, *shares, 0.7], name=prefix)


def overlay_views(prefixes: Sequence[str], horizon: float | None = None) -> list[rrb.View]:
    """One panel per overlaid quantity (:attr:`View.overlay`) with every run on the same axes."""
    import rerun.blueprint as rrb

    return [
        rrb.TimeSeriesView(
            origin="/",
            contents=[entity(p, view.key, "**") for p in prefixes],
            name=view.overlay,
            plot_legend=rrb.PlotLegend(view.legend),
            axis_x=_time_axis(horizon),
        )
        for view in VIEWS
        if view.overlay
    ]


def blueprint(
    prefixes: Sequence[str],
    n: int,
    reach: float,
    spatial: bool = False,
    *,
    bounds: Bounds | None = None,
    horizon: float | None = None,
    lambda_zero: Sequence[str] = (),
) -> rrb.Blueprint:
    """One column per run; the first screen shows the arm, the joints, θ̂ and V at once.

    ``bounds``, ``horizon``: as :func:`run_views`; ``lambda_zero``: the prefixes of the runs
    whose λ is identically zero.
    """
    import rerun.blueprint as rrb

    columns = [
        _layout(prefix, n, reach, spatial, len(prefixes) == 1, bounds=bounds, horizon=horizon,
                lambda_zero=prefix in lambda_zero)
        for prefix in prefixes
    ]  # fmt: skip
    if len(columns) == 1:
        root = columns[0]
    else:
        overlay = rrb.Grid(*overlay_views(prefixes, horizon), grid_columns=2, name="both laws")
        root = rrb.Tabs(rrb.Horizontal(*columns, name="side by side"), overlay)
    return rrb.Blueprint(
        root,
        rrb.TimePanel(state="collapsed"),
        rrb.BlueprintPanel(state="hidden"),
        rrb.SelectionPanel(state="hidden"),
    )
