"""A co-simulation's rerun recording: what is sent, from the table of :mod:`.schema`.

The recording is named after the command and the scenario (``vatc cosim paper``) and
carries as recording properties: ``scenario`` (name, source and the TOML text it was loaded
from), ``run`` (step, order, horizon, gains and law of each run) and, once the runs are done,
``metrics`` (the tracking metrics, per run for ``vatc compare --cosim``).

Everything is sent in columns (``send_columns``) from the master's preallocated arrays: once
at the end, or chunk by chunk when streaming live. Where it goes: :mod:`.sinks`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np

from vatc.cosim.traces import arm, schema
from vatc.cosim.traces.schema import (
    BOUND,
    EVENTS,
    LOG_BOUND,
    TIMELINE,
    V_DOT,
    entity,
    sim_time_ns,
)
from vatc.cosim.traces.sinks import Sinks
from vatc.model import ManipulatorModel

if TYPE_CHECKING:
    from vatc.cosim.bound import BoundTerms
    from vatc.cosim.master import CosimResult


@dataclass
class _Sent:
    """What a recording has sent so far, per run (prefix): the runs styled (in order: their
    colours shift), W's carry across chunks and its terms, the URDF trees logged."""

    styled: list[str] = field(default_factory=list)
    carry: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)
    terms: dict[str, BoundTerms] = field(default_factory=dict)
    urdf_trees: dict = field(default_factory=dict)  # prefix -> rerun UrdfTree (meshes once)


class Recording(Sinks):
    """A rerun recording: its sinks (:class:`~.sinks.Sinks`: an .rrd file, a spawned viewer,
    a running viewer; nothing is opened if none is asked for) and what is sent to them.
    ``certified_bound``: W from certified constants (:func:`vatc.cosim.bound.bound_terms`),
    else the μ = 0 bound."""

    def __init__(self, *, certified_bound: bool = False, **sinks: Any) -> None:
        super().__init__(**sinks)
        self.certified_bound = certified_bound

    @cached_property
    def _sent(self) -> _Sent:
        return _Sent()

    # -- content ---------------------------------------------------------------------------
    def style(
        self, prefix: str, model: ManipulatorModel, gamma_bar: float | None, bound: str = ""
    ) -> None:
        """Static parts of one run: each series' legend, colour and width, the arm's base;
        ``bound`` says in W's legends which W it is (:attr:`~vatc.cosim.bound.BoundTerms.label`)."""
        if self.stream is None or prefix in self._sent.styled:
            return
        import rerun as rr

        run = len(self._sent.styled)  # runs get shifted colours and named legends (overlays)
        self._sent.styled.append(prefix)
        tag = f"{prefix} " if prefix else ""
        for series in schema.run_series(model.n, model.description.unknown, gamma_bar):
            self.stream.log(
                series.path(prefix),
                rr.SeriesLines(
                    colors=[series.colour(run)],
                    names=[series.legend.format(tag=tag, bound=bound)],
                    widths=[series.width],
                ),
                static=True,
            )
        arm.send_base(self.stream, prefix, model)

    def send(
        self,
        prefix: str,
        result: CosimResult,
        model: ManipulatorModel,
        gamma_bar: float | None = None,
    ) -> None:
        """Send the rows of ``result`` (a :class:`~vatc.cosim.master.CosimResult`) in columns:
        every series of :func:`.schema.run_series`, then the arm."""
        if self.stream is None or len(result.time) == 0:
            return
        import rerun as rr

        self.style(prefix, model, gamma_bar, self._terms(prefix, result).label)
        send = self.stream.send_columns
        ns = sim_time_ns(result.time)
        index = [rr.TimeColumn(TIMELINE, duration=ns)]

        def scalars(path: str, values: np.ndarray, at: list = index) -> None:
            send(
                path,
                indexes=at,
                columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=float)),
            )

        n, unknown = result.q.shape[1], model.description.unknown
        for series in schema.run_series(n, unknown, gamma_bar):
            if series.values is not None:
                scalars(series.path(prefix), series.values(result))
        self._send_bound(prefix, result, scalars)
        # the arm where q and q_d are finite: in 3D (a URDF arm) or as 2D line strips
        finite = np.isfinite(result.q).all(axis=1) & np.isfinite(result.q_ref).all(axis=1)
        if not finite.any():
            return
        q, q_ref = result.q[finite], result.q_ref[finite]
        if arm.is_spatial(model):
            arm.send_arm_3d(self.stream, prefix, model, ns[finite], q, q_ref, self._sent.urdf_trees)
            return
        strips, ghost = arm.arm_points(model, q), arm.arm_points(model, q_ref)
        index = [rr.TimeColumn(TIMELINE, duration=ns[finite])]
        width = 0.012 * arm.reach(model)
        arm.send_arm_strips(self.stream, prefix, index, strips, ghost, rr.LineStrips2D, width)

    def _terms(self, prefix: str, result: CosimResult) -> BoundTerms:
        """The terms of W of the run ``prefix`` (once a run: certifying may take minutes)."""
        from vatc.cosim.bound import bound_terms

        if prefix not in self._sent.terms:
            self._sent.terms[prefix] = bound_terms(result.scenario, self.certified_bound)
        return self._sent.terms[prefix]

    def _send_bound(self, prefix: str, result: CosimResult, scalars: Callable) -> None:
        """W(t) of the invariance check (and its log₁₀) and V̇ per step, continued across
        live chunks."""
        import rerun as rr

        from vatc.cosim.bound import continue_bound

        time, v, lam = result.time, result.V, result.lam
        carry = self._sent.carry.get(prefix)
        head: list[float] = []
        if carry is None:  # the first row: W(t_0) = V(t_0), and no V̇ yet
            carry = (float(time[0]), float(v[0]), float(lam[0]), float(v[0]))
            head, time, v, lam = [float(v[0])], time[1:], v[1:], lam[1:]
        t0, w0, lam0, v0 = carry
        w = continue_bound(self._terms(prefix, result), time, lam, (t0, w0, lam0))
        scalars(BOUND.path(prefix), np.concatenate([head, w]))
        scalars(LOG_BOUND.path(prefix), schema.log10(np.concatenate([head, w])))
        if len(time) == 0:
            self._sent.carry[prefix] = carry
            return
        v_dot = np.diff(np.concatenate([[v0], v])) / np.diff(np.concatenate([[t0], time]))
        scalars(V_DOT.path(prefix), v_dot, [rr.TimeColumn(TIMELINE, duration=sim_time_ns(time))])
        self._sent.carry[prefix] = (float(time[-1]), float(w[-1]), float(lam[-1]), float(v[-1]))

    def event(self, prefix: str, t: float, text: str, level: str = "ERROR") -> None:
        """A text-log line at sim time t (why a run stopped)."""
        if self.stream is None:
            return
        import rerun as rr

        self.stream.set_time(TIMELINE, duration=sim_time_ns(t if math.isfinite(t) else 0.0)[()])
        self.stream.log(entity(prefix, EVENTS), rr.TextLog(text, level=level))
        self.stream.reset_time()

    def __enter__(self) -> Recording:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Traces up to a fault or Ctrl-C are still saved: only a bug in vatc drops them.
        if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
            self.close()
        else:
            self.abort()
