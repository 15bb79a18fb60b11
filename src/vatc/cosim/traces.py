"""Traces of a co-simulation in rerun: time series, a 2D animation of the arm, a blueprint.

Entity paths (``P`` is empty for one run, ``variant`` / ``traditional`` for ``vatc compare``):

=========================  =====================================================
``P/joint{i}/q``           q_i, beside ``P/joint{i}/q_ref`` (the reference q_d,i)
``P/error/e{i}``           q̃_i = q_i − q_d,i
``P/torque/tau{i}``        τ_i of (11)
``P/theta/theta_hat{j}``   θ̂_j, beside ``P/theta/theta{j}`` (the true θ_j)
``P/filtered/s{i}``        s_i = q̃̇_i + α q̃_i, the filtered error of the control law (11)
``P/lyapunov/V``           V of (24), halved form, with the plant's true parameters, beside
                           ``P/lyapunov/bound``: W(t) of the invariance check (V ≤ W where
                           the proof holds; :mod:`vatc.cosim.bound`)
``P/lyapunov_rate/V_dot``  V̇ over each step, (V(t_k) − V(t_{k−1}))/H (from t_1 on)
``P/lambda/lambda``        λ(t) of (12)
``P/speed/dq_norm``        ‖q̇‖, beside ``P/speed/gamma_bar`` (the bound γ̄ of A2)
``P/arm/links``            the arm (line strip base → joint 1 → … → tip)
``P/arm/reference``        the reference pose q_d (a grey ghost)
``P/arm/joints``           a URDF arm's joint origins (3D points; its links and ghost
                           are 3D line strips, its body frames ``P/arm/frames`` axes)
``P/arm/robot/...``        a URDF arm's own meshes (rerun's URDF loader), moving with q
``P/events``               why the run stopped, if it stopped early (text log)
=========================  =====================================================

The recording is named after the command and the scenario (``vatc cosim paper``) and
carries as recording properties: ``scenario`` (name, source and the TOML text it was loaded
from), ``run`` (step, order, horizon, gains and law of each run) and, once the runs are done,
``metrics`` (the tracking metrics, per run for ``vatc compare --cosim``). With more than
one run the blueprint has a tab with both laws on the same axes (q̃, τ, θ̂, V).

The timeline is ``sim_time`` (simulated seconds). Every time-series entity has one row per
communication point. Everything is sent in columns (``send_columns``) from the master's
preallocated arrays: once at the end, or chunk by chunk when streaming live.

Forward kinematics of the animation: link i points along its absolute angle φ_i (the model's
``link_angles``, so the description's angle convention holds), measured from the zero axis;
gravity points at ``gravity_angle`` from that axis and is drawn downwards on screen. A URDF
(spatial) arm is drawn in 3D instead (:func:`send_arm_3d`), from the model's own forward
kinematics, in the URDF base frame (z up, as gravity is −z of the root).
"""

from __future__ import annotations

import math
import os
import shutil
import socket
import sys
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType, TracebackType
from typing import TYPE_CHECKING, TypeVar
from urllib.parse import urlsplit

import numpy as np

from vatc.errors import VatcInputError, VatcOutputError
from vatc.model import ArmDescription, ManipulatorModel, SpatialArmDescription

if TYPE_CHECKING:  # rerun is imported lazily at run time (its import is slow)
    import rerun
    import rerun.blueprint as rrb

    from vatc.cosim.bound import BoundTerms
    from vatc.cosim.master import CosimResult

TIMELINE = "sim_time"


def sim_time_ns(t: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """Sim time as whole nanoseconds: rerun truncates float seconds (1.025 s became 1.024999999)."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


APPLICATION = "vatc"
DEFAULT_PORT = 9876
FLUSH_TIMEOUT = 5.0  # s a live sink may take to deliver the last traces
PROBE_TIMEOUT = 2.0  # s to find out whether a gRPC server answers at --connect
SPAWN_TIMEOUT = 15.0  # s for a spawned viewer to listen
HOST = "127.0.0.1"  # what vatc starts listens here only
#: live streams whose server stopped reading: kept (dropping one would wait for the server)
_ABANDONED: list = []
PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
]
GREY = (150, 150, 150)
GHOST = (200, 200, 200, 90)
LINKS = (240, 240, 240)


def colour(i: int) -> tuple[int, int, int]:
    return PALETTE[i % len(PALETTE)]


def entity(prefix: str, *parts: str) -> str:
    """``/prefix/part/...`` (no prefix for a single run)."""
    return "/" + "/".join(p for p in (prefix, *parts) if p)


_Description = TypeVar("_Description", ArmDescription, SpatialArmDescription)


def _described_as(model: ManipulatorModel, kind: type[_Description]) -> _Description:
    """``model.description``, checked to be a planar (``ArmDescription``) or a URDF arm."""
    d = model.description
    if not isinstance(d, kind):
        raise TypeError(f"arm {d.name!r}: a {kind.__name__} expected, got a {type(d).__name__}")
    return d


def arm_points(model: ManipulatorModel, q: np.ndarray) -> np.ndarray:
    """Joint positions (K, n + 1, 2) of the arm at the angles q (K, n), base at the origin.

    Screen coordinates of rerun's 2D view (y points down), so that gravity points down.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    d = _described_as(model, ArmDescription)
    phi = model.link_angles(q.T)  # absolute link angles, as the dynamics use them
    gravity_angle = d.gravity_angle
    pts = np.zeros((q.shape[0], d.n + 1, 2))
    for i, link in enumerate(d.links):
        pts[:, i + 1, 0] = pts[:, i, 0] + link.l * np.sin(phi[i] - gravity_angle)
        pts[:, i + 1, 1] = pts[:, i, 1] + link.l * np.cos(phi[i] - gravity_angle)
    return pts


def run_views(
    prefix: str, n: int, reach: float, spatial: bool = False
) -> tuple[rrb.Spatial2DView, list[rrb.TimeSeriesView], list[rrb.TimeSeriesView]]:
    """The views of one run: the arm, q vs q_d per joint, q̃, τ, θ̂ vs θ, V, λ, ‖q̇‖.

    ``spatial``: the arm in a 3D view (a URDF arm) instead of the 2D one.
    """
    import rerun.blueprint as rrb

    label = f"{prefix}: " if prefix else ""
    r = 1.15 * reach
    if spatial:
        arm = rrb.Spatial3DView(
            origin=entity(prefix, "arm"), name=f"{label}arm in 3D (reference: ghost)"
        )
    else:
        arm = rrb.Spatial2DView(
            origin=entity(prefix, "arm"),
            name=f"{label}arm (reference: ghost)",
            visual_bounds=rrb.VisualBounds2D(x_range=[-r, r], y_range=[-r, r]),
        )

    def series(path: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=entity(prefix, path), name=f"{label}{name}")

    joints = [series(f"joint{i}", f"q{i} vs q_d{i} (rad)") for i in range(1, n + 1)]
    rest = [
        series("error", "tracking error q̃ (rad)"),
        series("torque", "τ (N·m)"),
        series("theta", "θ_hat vs true θ"),
        series("lyapunov", "V of (24), halved, and the bound W"),
        series("lambda", "λ(t)"),
        series("speed", "‖q̇‖ (rad/s) and γ̄"),
        series("filtered", "filtered error s"),
        series("lyapunov_rate", "V̇ (per step)"),
    ]
    return arm, joints, rest


OVERLAID = (
    ("error", "q̃ (rad), both laws"),
    ("torque", "τ (N·m), both laws"),
    ("theta", "θ_hat, both laws"),
    ("lyapunov", "V and W, both laws"),
)


def overlay_views(prefixes: Sequence[str]) -> list[rrb.TimeSeriesView]:
    """One view per quantity of :data:`OVERLAID` with every run on the same axes."""
    import rerun.blueprint as rrb

    return [
        rrb.TimeSeriesView(
            origin="/", contents=[entity(p, path, "**") for p in prefixes], name=name
        )
        for path, name in OVERLAID
    ]


def blueprint(
    prefixes: Sequence[str], n: int, reach: float, spatial: bool = False
) -> rrb.Blueprint:
    """One column per run; the first screen shows the arm, the joints, θ̂ and V at once."""
    import rerun.blueprint as rrb

    columns = []
    for prefix in prefixes:
        arm, joints, rest = run_views(prefix, n, reach, spatial)
        error, torque, theta, lyap, lam, speed, filtered, rate = rest
        grid = rrb.Grid(*joints, error, filtered, torque, lam, speed, rate, grid_columns=2)
        if len(prefixes) == 1:
            left = rrb.Vertical(arm, theta, lyap, row_shares=[2, 1, 1])
            columns.append(rrb.Horizontal(left, grid, column_shares=[2, 3]))
        else:
            top = rrb.Horizontal(arm, theta, lyap)
            columns.append(rrb.Vertical(top, grid, row_shares=[2, 3], name=prefix))
    if len(columns) == 1:
        root = columns[0]
    else:
        overlay = rrb.Grid(*overlay_views(prefixes), grid_columns=2, name="both laws")
        root = rrb.Tabs(rrb.Horizontal(*columns, name="side by side"), overlay)
    return rrb.Blueprint(
        root,
        rrb.TimePanel(state="collapsed"),
        rrb.BlueprintPanel(state="hidden"),
        rrb.SelectionPanel(state="hidden"),
    )


class Recording:
    """A rerun recording with its sinks: an .rrd file, a spawned viewer, a running viewer.

    The .rrd is written to a temporary file beside the target and renamed on :meth:`close`
    (no half-written recording). Nothing is opened if no sink is asked for. The file and the
    live sinks are two streams of the same recording (one application and recording id), so
    that a live server that stops reading can be given up after :data:`FLUSH_TIMEOUT` without
    holding up the file.
    """

    def __init__(
        self,
        *,
        rrd: str | Path | None = None,
        spawn: bool = False,
        connect: str | None = None,
        blueprint: rrb.Blueprint | None = None,
        name: str = "vatc cosim",
        properties: dict[str, dict] | None = None,
    ) -> None:
        self.rrd = None if rrd is None else Path(rrd)
        self.live = False  # set below once a live sink is there
        self.stream: _Streams | None = None
        self._file = None
        self._live = None
        self._tmp: Path | None = None
        self._styled: list[str] = []
        self._carry: dict[str, tuple[float, float, float, float]] = {}
        self._terms: dict[str, BoundTerms] = {}
        self._urdf_trees: dict = {}  # prefix -> rerun UrdfTree logged (meshes sent once)
        if self.rrd is None and not (spawn or connect):
            return
        import rerun as rr

        if self.rrd is not None:
            from vatc.outputs import output_folder, temporary_beside

            output_folder("--rrd", self.rrd, create=True)
            self._tmp = temporary_beside(self.rrd, ".rrd.tmp")
        spawn_url = f"rerun+http://{HOST}:{DEFAULT_PORT}/proxy"
        live_sinks = []
        if spawn:
            spawn_viewer(DEFAULT_PORT)
            live_sinks.append(rr.GrpcSink(spawn_url))
        if connect is not None and connect != (spawn_url if spawn else None):
            sink = _connect_sink(rr, connect)
            if sink is not None:
                live_sinks.append(sink)
        self.live = bool(live_sinks)
        if self.rrd is None and not self.live:  # nothing answers at --connect, no other sink
            return
        recording_id = str(uuid.uuid4())
        streams = []
        if self._tmp is not None:
            self._file = rr.RecordingStream(APPLICATION, recording_id=recording_id)
            try:
                self._file.set_sinks(rr.FileSink(str(self._tmp)), default_blueprint=blueprint)
                self._file.send_recording_name(name)
            except RuntimeError:  # the file sink cannot write its header (a full disk)
                if not _disk_full(self._tmp):
                    raise
                self.abort()
                raise VatcOutputError(
                    "--rrd", self.rrd, "No space left on device; the recording was not saved"
                ) from None
            streams.append(self._file)
        if live_sinks:
            self._live = rr.RecordingStream(APPLICATION, recording_id=recording_id)
            self._live.set_sinks(*live_sinks, default_blueprint=blueprint)
            streams.append(self._live)
        self.stream = _Streams(streams)
        self.stream.send_recording_name(name)
        for key, values in (properties or {}).items():
            self.property(key, values)

    def property(self, key: str, values: dict) -> None:
        """A recording property (``/__properties/<key>``): plain values, None left out."""
        if self.stream is None:
            return
        import rerun as rr

        kept = {k: v for k, v in values.items() if v is not None}
        if kept:
            self.stream.send_property(key, rr.AnyValues(**kept))

    # -- content ---------------------------------------------------------------------------
    def style(self, prefix: str, model: ManipulatorModel, gamma_bar: float | None) -> None:
        """Static parts of one run: series names and colours, the arm's base."""
        if self.stream is None or prefix in self._styled:
            return
        import rerun as rr

        run = len(self._styled)  # runs get shifted colours and named legends (overlays)
        self._styled.append(prefix)
        tag = f"{prefix} " if prefix else ""

        def c(i: int) -> tuple[int, int, int]:
            return colour(i + 3 * run)

        # (entity parts, colour, legend name, line width)
        styles: list[tuple[tuple[str, ...], tuple, str, float]] = []
        for i in range(1, model.n + 1):
            styles += [
                ((f"joint{i}", "q"), c(i - 1), f"q{i}", 2.0),
                ((f"joint{i}", "q_ref"), GREY, f"q_d{i}", 1.5),
                (("error", f"e{i}"), c(i - 1), f"{tag}q̃{i}", 1.5),
                (("filtered", f"s{i}"), c(i - 1), f"{tag}s{i}", 1.5),
                (("torque", f"tau{i}"), c(i - 1), f"{tag}τ{i}", 1.5),
            ]
        for j, pname in enumerate(model.description.unknown, start=1):
            styles += [
                (("theta", f"theta_hat{j}"), c(j - 1), f"{tag}θ_hat{j} ({pname})", 2.0),
                (("theta", f"theta{j}"), GREY, f"θ{j} = {pname} (true)", 1.5),
            ]
        styles += [
            (("lyapunov", "V"), c(4), f"{tag}V", 1.5),
            (("lyapunov", "bound"), GREY, f"{tag}W (invariance bound)", 1.5),
            (("lyapunov_rate", "V_dot"), c(4), f"{tag}V̇", 1.5),
            (("lambda", "lambda"), c(2), f"{tag}λ", 1.5),
            (("speed", "dq_norm"), c(0), f"{tag}‖q̇‖", 1.5),
        ]
        if gamma_bar is not None:
            styles.append((("speed", "gamma_bar"), GREY, "γ̄ (A2)", 1.5))
        log = self.stream.log
        for parts, color, name, width in styles:
            log(
                entity(prefix, *parts),
                rr.SeriesLines(colors=[color], names=[name], widths=[width]),
                static=True,
            )
        base = rr.Points3D if is_spatial(model) else rr.Points2D
        log(
            entity(prefix, "arm", "base"),
            base([[0.0] * (3 if is_spatial(model) else 2)], radii=[0.05], colors=[(214, 39, 40)]),
            static=True,
        )

    def send(
        self,
        prefix: str,
        result: CosimResult,
        model: ManipulatorModel,
        gamma_bar: float | None = None,
    ) -> None:
        """Send the rows of ``result`` (a :class:`~vatc.cosim.master.CosimResult`) in columns."""
        if self.stream is None or len(result.time) == 0:
            return
        import rerun as rr

        self.style(prefix, model, gamma_bar)
        send = self.stream.send_columns
        ns = sim_time_ns(result.time)
        index = [rr.TimeColumn(TIMELINE, duration=ns)]

        def scalars(path: str, values: np.ndarray) -> None:
            send(
                path,
                indexes=index,
                columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=float)),
            )

        n, l = result.q.shape[1], result.theta_hat.shape[1]
        for i in range(n):
            scalars(entity(prefix, f"joint{i + 1}", "q"), result.q[:, i])
            scalars(entity(prefix, f"joint{i + 1}", "q_ref"), result.q_ref[:, i])
            scalars(entity(prefix, "error", f"e{i + 1}"), result.e[:, i])
            scalars(entity(prefix, "torque", f"tau{i + 1}"), result.tau[:, i])
        for j in range(l):
            scalars(entity(prefix, "theta", f"theta_hat{j + 1}"), result.theta_hat[:, j])
            scalars(
                entity(prefix, "theta", f"theta{j + 1}"), np.full(len(result.time), result.theta[j])
            )
        for i in range(n):
            scalars(entity(prefix, "filtered", f"s{i + 1}"), result.s[:, i])
        scalars(entity(prefix, "lyapunov", "V"), result.V)
        self._send_bound(prefix, result, scalars)
        scalars(entity(prefix, "lambda", "lambda"), result.lam)
        scalars(entity(prefix, "speed", "dq_norm"), result.dq_norm)
        if gamma_bar is not None:
            scalars(entity(prefix, "speed", "gamma_bar"), np.full(len(result.time), gamma_bar))
        finite = np.isfinite(result.q).all(axis=1) & np.isfinite(result.q_ref).all(axis=1)
        if finite.any() and is_spatial(model):
            q, q_ref = result.q[finite], result.q_ref[finite]
            send_arm_3d(self.stream, prefix, model, ns[finite], q, q_ref, self._urdf_trees)
        elif finite.any():
            arm_index = [rr.TimeColumn(TIMELINE, duration=ns[finite])]
            strips = arm_points(model, result.q[finite])
            ghost = arm_points(model, result.q_ref[finite])
            send_arm_strips(
                self.stream, prefix, arm_index, strips, ghost, rr.LineStrips2D, 0.012 * reach(model)
            )

    def _send_bound(self, prefix: str, result: CosimResult, scalars: Callable) -> None:
        """W(t) of the invariance check and V̇ per step, continued across live chunks."""
        import rerun as rr

        from vatc.cosim.bound import bound_terms, continue_bound

        if prefix not in self._terms:
            self._terms[prefix] = bound_terms(result.scenario)
        time, v, lam = result.time, result.V, result.lam
        carry = self._carry.get(prefix)
        head: list[float] = []
        if carry is None:  # the first row: W(t_0) = V(t_0), and no V̇ yet
            carry = (float(time[0]), float(v[0]), float(lam[0]), float(v[0]))
            head, time, v, lam = [float(v[0])], time[1:], v[1:], lam[1:]
        t0, w0, lam0, v0 = carry
        w = continue_bound(self._terms[prefix], time, lam, (t0, w0, lam0))
        scalars(entity(prefix, "lyapunov", "bound"), np.concatenate([head, w]))
        if len(time) == 0:
            self._carry[prefix] = carry
            return
        v_dot = np.diff(np.concatenate([[v0], v])) / np.diff(np.concatenate([[t0], time]))
        assert self.stream is not None  # called while the recording is open
        self.stream.send_columns(
            entity(prefix, "lyapunov_rate", "V_dot"),
            indexes=[rr.TimeColumn(TIMELINE, duration=sim_time_ns(time))],
            columns=rr.Scalars.columns(scalars=np.ascontiguousarray(v_dot)),
        )
        self._carry[prefix] = (float(time[-1]), float(w[-1]), float(lam[-1]), float(v[-1]))

    def event(self, prefix: str, t: float, text: str, level: str = "ERROR") -> None:
        """A text-log line at sim time t (why a run stopped)."""
        if self.stream is None:
            return
        import rerun as rr

        self.stream.set_time(TIMELINE, duration=sim_time_ns(t if math.isfinite(t) else 0.0)[()])
        self.stream.log(entity(prefix, "events"), rr.TextLog(text, level=level))
        self.stream.reset_time()

    def close(self) -> None:
        """Close the file (footer written, moved into place), then flush the live sinks for at
        most :data:`FLUSH_TIMEOUT` s: a server that does not take everything by then is left
        with one warning line (the local outputs are complete)."""
        if self.stream is None:
            return
        self.stream = None
        if self._file is not None:
            self._close_file()
        live, self._live = self._live, None
        if live is None:
            return
        try:
            live.flush(timeout_sec=FLUSH_TIMEOUT)
        except RuntimeError:
            print(
                f"vatc cosim: warning: the rerun server did not take the traces within "
                f"{FLUSH_TIMEOUT:g} s; gave up streaming (local outputs are complete)",
                file=sys.stderr,
            )
            _abandon(live)
            return
        live.disconnect()

    def _close_file(self) -> None:
        """Flush and close the file stream, then move the .rrd into place. A recording that
        could not be written whole (a full disk: rerun's file writer stops) is not renamed
        into place: the temporary file is removed and :class:`~vatc.errors.VatcOutputError`
        names ``--rrd`` (never exit 0 with a lost file)."""
        from vatc.outputs import commit

        assert self._file is not None
        failed = None
        try:
            self._file.flush()
        except RuntimeError as err:
            failed = str(err)
        self._file.disconnect()  # closes the file sink (footer written)
        self._file = None
        if self._tmp is None or self.rrd is None:
            return
        if _disk_full(self._tmp):
            failed = "No space left on device"
        if failed:
            self.abort()
            raise VatcOutputError("--rrd", self.rrd, f"{failed}; the recording was not saved")
        commit(self._tmp, self.rrd, option="--rrd")
        self._tmp = None

    def abort(self) -> None:
        """Drop the recording (remove the temporary .rrd)."""
        self.stream = None
        for attr in ("_file", "_live"):
            stream = getattr(self, attr)
            setattr(self, attr, None)
            if stream is not None:
                try:
                    stream.flush(timeout_sec=FLUSH_TIMEOUT)
                    stream.disconnect()
                except Exception:
                    _abandon(stream)
        if self._tmp is not None:
            from vatc.outputs import discard

            discard(self._tmp)  # removed and unregistered (it came from temporary_beside)
        self._tmp = None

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


def _disk_full(path: Path) -> bool:
    """Whether the filesystem of ``path`` has no room left (the .rrd writer then stopped)."""
    try:
        st = os.statvfs(path.parent)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 4096


class _Streams:
    """The same calls on every stream of one recording (the file's and the live one)."""

    def __init__(self, streams: list) -> None:
        self.streams = streams

    def __getattr__(self, name: str) -> Callable:
        calls = [getattr(stream, name) for stream in self.streams]

        def fan_out(*args: object, **kwargs: object) -> None:
            for call in calls:
                call(*args, **kwargs)

        return fan_out


def _abandon(stream: object) -> None:
    """Give up a live stream whose server stopped reading. Dropping or disconnecting it waits
    for the server without end, so it is never dropped: one extra reference that nothing
    releases (not even the interpreter's teardown, which would run its ``__del__``), and
    rerun's flush at exit is skipped (it would wait too)."""
    import ctypes

    import rerun as rr

    _ABANDONED.append(stream)
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(stream))
    rr.unregister_shutdown()


def require_display() -> None:
    """``--spawn`` needs a display (Linux: $DISPLAY or $WAYLAND_DISPLAY): else one line, now."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise VatcInputError(
            "--spawn",
            "a display for the rerun viewer ($DISPLAY or $WAYLAND_DISPLAY; else use --rrd)",
            "none set",
        )


def viewer_command(port: int) -> list[str]:
    """The command that starts a rerun viewer listening on 127.0.0.1:``port`` only."""
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    return [exe, "--bind", HOST, "--port", str(port), "--memory-limit", "75%"]


def _listening(port: int, timeout: float = 0.2) -> bool:
    try:
        socket.create_connection((HOST, port), timeout=timeout).close()
        return True
    except OSError:
        return False


def spawn_viewer(port: int = DEFAULT_PORT) -> None:
    """Start a rerun viewer on 127.0.0.1:``port`` (or use the one already there), detached.

    A viewer that exits or does not listen within :data:`SPAWN_TIMEOUT` s is bad input of
    ``--spawn`` (one line with its last message), before anything runs.
    """
    import subprocess
    import tempfile
    import time

    require_display()
    if _listening(port):
        return
    command = viewer_command(port)
    with tempfile.TemporaryFile() as log:
        try:
            proc = subprocess.Popen(
                command,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=log,
                start_new_session=True,  # the viewer outlives the run
            )
        except OSError as err:
            raise VatcInputError("--spawn", "the rerun viewer", f"{command[0]}: {err}") from None
        deadline = time.monotonic() + SPAWN_TIMEOUT
        while not _listening(port):
            code = proc.poll()
            if code is not None or time.monotonic() > deadline:
                if code is None:
                    proc.kill()
                    proc.wait()
                log.seek(0)
                lines = log.read().decode("utf-8", "replace").strip().splitlines()
                why = lines[-1] if lines else "no message"
                what = f"exited with code {code}" if code is not None else "did not listen"
                raise VatcInputError(
                    "--spawn", "a rerun viewer that starts", f"{what}: {why}"
                ) from None
            time.sleep(0.1)


#: the client's opening of an HTTP/2 connection (gRPC runs on it): the preface and an empty
#: SETTINGS frame; a server answers with its own SETTINGS frame (RFC 9113, section 3.4)
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])


def _probe(host: str, port: int, speaks_h2: bool) -> str | None:
    """None if a server at host:port answers within :data:`PROBE_TIMEOUT` s, else why not.

    With ``speaks_h2`` (plain ``rerun+http``), the server must also answer the HTTP/2
    opening: one that accepts the connection but never reads would otherwise leave rerun's
    client waiting for ever when the run ends.
    """
    try:
        with socket.create_connection((host, port), timeout=PROBE_TIMEOUT) as sock:
            if not speaks_h2:
                return None
            sock.settimeout(PROBE_TIMEOUT)
            sock.sendall(_H2_PREFACE)
            head = b""
            while len(head) < 9:
                got = sock.recv(9 - len(head))
                if not got:
                    return "it closed the connection"
                head += got
    except TimeoutError:
        return f"no answer within {PROBE_TIMEOUT:g} s"
    except OSError as err:
        return err.strerror or type(err).__name__
    if head[3] != 4:  # frame type SETTINGS
        return "it does not speak gRPC (HTTP/2)"
    return None


def _connect_sink(rr: ModuleType, url: str) -> rerun.GrpcSink | None:
    """The gRPC sink of ``--connect URL``, or None (one warning) if no server answers there.

    A malformed URL is bad input (rerun's own RuntimeError would be a traceback). The probe
    bounds the connection wait: rerun's gRPC client, given a port where nothing listens,
    blocks for seconds and logs lines of its own, and given a server that accepts but never
    reads, waits for it without end when the stream is closed.
    """
    expected = "a rerun gRPC URL like rerun+http://127.0.0.1:9876/proxy"
    if not url.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        raise VatcInputError("--connect", expected, url)
    try:
        sink = rr.GrpcSink(url)
    except (RuntimeError, ValueError) as err:  # e.g. 'invalid endpoint "URL": invalid port'
        why = str(err).split('": ', 1)[-1]
        raise VatcInputError("--connect", expected, f"{url} ({why})") from None
    parts = urlsplit(url)
    if parts.hostname is None or parts.port is None:  # rerun's default port: let it try
        return sink
    problem = _probe(parts.hostname, parts.port, speaks_h2=url.startswith("rerun+http://"))
    if problem is not None:
        print(
            f"vatc cosim: warning: no rerun viewer at {url} ({problem}); not streaming there",
            file=sys.stderr,
        )
        return None
    return sink


def reach(model: ManipulatorModel) -> float:
    """The arm's reach Σ l_i (m): the half-width of the animation's view."""
    d = model.description
    if isinstance(d, SpatialArmDescription):
        from vatc.model.spatial import reach as spatial_reach

        return spatial_reach(d)
    return float(sum(link.l for link in d.links))


def send_arm_strips(
    stream: rerun.RecordingStream,
    prefix: str,
    index: list,
    strips: np.ndarray,
    ghost: np.ndarray,
    archetype: type[rerun.LineStrips2D] | type[rerun.LineStrips3D],
    width: float,
) -> None:
    """The arm (``P/arm/links``) and its reference ghost (``P/arm/reference``) as line strips
    of ``archetype`` (LineStrips2D or LineStrips3D), one strip per row of ``index``."""
    for part, points, colour_ in (("links", strips, LINKS), ("reference", ghost, GHOST)):
        path = entity(prefix, "arm", part)
        stream.send_columns(path, indexes=index, columns=archetype.columns(strips=points))
        stream.log(path, archetype.from_fields(colors=[colour_], radii=[width]), static=True)


def send_urdf_meshes(
    stream: rerun.RecordingStream,
    prefix: str,
    model: ManipulatorModel,
    index: list,
    q: np.ndarray,
    trees: dict,
) -> bool:
    """The URDF's own link meshes under ``P/arm/robot``, their chain joints driven by q(t).

    Through rerun's URDF loader (``rerun.urdf.UrdfTree``, rerun >= 0.28): the model's geometry
    and static transforms once, then each chain joint's transform in columns, a locked joint's
    at its value. ``package://`` meshes are found through the prefixes of
    :func:`vatc.model.urdf.package_roots` (given to rerun as ``AMENT_PREFIX_PATH``). False
    (nothing sent) where this rerun has no URDF loader or the file does not load; the joint
    frames and line strips are drawn either way. ``trees`` (prefix -> tree) holds the trees
    already logged: their geometry is not sent again.
    """
    import rerun as rr

    from vatc.model.urdf import package_roots

    tree_api = getattr(getattr(rr, "urdf", None), "UrdfTree", None)
    d = _described_as(model, SpatialArmDescription)
    if tree_api is None or not d.urdf:
        return False
    before = os.environ.get("AMENT_PREFIX_PATH")
    prefixes = [str(root.parent) for root in package_roots()] + ([before] if before else [])
    os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes)
    try:
        tree = trees.get(prefix)
        if tree is None:
            tree = tree_api.from_file_path(
                d.urdf, entity(prefix, "arm", "robot")[1:], frame_prefix=f"{prefix or 'run'}/"
            )
            # each real stream of the recording (file, live): the loader takes no wrapper
            for one in getattr(stream, "streams", [stream]):
                tree.log_to_recording(one)
            for name, value in d.locked:
                stream.log(
                    entity(prefix, "arm", "robot", "joints", name),
                    tree.get_joint_by_name(name).compute_transform(value, clamp=False),
                    static=True,
                )
            trees[prefix] = tree
        for k, joint in enumerate(d.joints):
            columns = tree.get_joint_by_name(joint.name).compute_transform_columns(
                q[:, k], clamp=False
            )
            stream.send_columns(
                entity(prefix, "arm", "robot", "joints", joint.name), indexes=index, columns=columns
            )
    except (RuntimeError, ValueError, OSError, AttributeError) as err:
        print(f"vatc cosim: warning: no URDF meshes in the traces: {err}", file=sys.stderr)
        return False
    finally:
        if before is None:
            os.environ.pop("AMENT_PREFIX_PATH", None)
        else:
            os.environ["AMENT_PREFIX_PATH"] = before
    return True


def is_spatial(model: ManipulatorModel) -> bool:
    """Whether the model is a URDF (spatial) arm, drawn in 3D."""
    return isinstance(model.description, SpatialArmDescription)


def send_arm_3d(
    stream: rerun.RecordingStream,
    prefix: str,
    model: ManipulatorModel,
    ns: np.ndarray,
    q: np.ndarray,
    q_ref: np.ndarray,
    trees: dict | None = None,
) -> None:
    """A spatial arm in 3D along the run: links (base → joints → tip) as a line strip, the
    joint origins as points, each body frame as three axes (x red, y green, z blue), and the
    reference pose q_d as a grey ghost; in columns over the time stamps ``ns``. ``trees``
    keeps the URDF meshes logged per prefix, so that a run streamed in chunks sends them once.
    """
    import rerun as rr

    from vatc.model.spatial import forward_kinematics

    fk = forward_kinematics(_described_as(model, SpatialArmDescription)).map(len(ns))
    points, frames = (np.array(x) for x in fk(q.T))
    ghost, _ = (np.array(x) for x in fk(q_ref.T))
    n = model.n
    strips = points.reshape(3, len(ns), n + 2).transpose(1, 2, 0)  # (K, n + 2, 3)
    ghost_strips = ghost.reshape(3, len(ns), n + 2).transpose(1, 2, 0)
    rot = frames.reshape(3, len(ns), n, 3).transpose(1, 2, 0, 3)  # (K, n, 3 rows, 3 cols)
    size = 0.08 * reach(model)
    origins = strips[:, 1 : n + 1]
    width = 0.006 * reach(model)
    index = [rr.TimeColumn(TIMELINE, duration=ns)]
    send = stream.send_columns
    send_arm_strips(stream, prefix, index, strips, ghost_strips, rr.LineStrips3D, width)
    send(
        entity(prefix, "arm", "joints"),
        indexes=index,
        columns=rr.Points3D.columns(positions=origins.reshape(-1, 3)).partition([n] * len(ns)),
    )
    # body frames: n arrows per axis, from each joint origin along the columns of R_k
    vectors = (rot.transpose(0, 1, 3, 2) * size).reshape(len(ns), 3 * n, 3)  # x, y, z per body
    starts = np.repeat(origins, 3, axis=1)
    send(
        entity(prefix, "arm", "frames"),
        indexes=index,
        columns=rr.Arrows3D.columns(
            vectors=vectors.reshape(-1, 3), origins=starts.reshape(-1, 3)
        ).partition([3 * n] * len(ns)),
    )
    send_urdf_meshes(stream, prefix, model, index, q, {} if trees is None else trees)
    axis_colours = [(214, 39, 40), (44, 160, 44), (31, 119, 180)] * n
    stream.log(
        entity(prefix, "arm", "frames"),
        rr.Arrows3D.from_fields(colors=axis_colours, radii=[0.2 * width]),
        static=True,
    )
    stream.log(
        entity(prefix, "arm", "joints"),
        rr.Points3D.from_fields(colors=[(255, 127, 14)], radii=[1.5 * width]),
        static=True,
    )
