"""Traces of a co-simulation in rerun: time series, a 2D animation of the arm, a blueprint.

Entity paths (``P`` is empty for one run, ``variant`` / ``traditional`` for ``vatc compare``):

=========================  =====================================================
``P/joint{i}/q``           q_i, beside ``P/joint{i}/q_ref`` (the reference q_d,i)
``P/error/e{i}``           q̃_i = q_i − q_d,i
``P/torque/tau{i}``        τ_i of (11)
``P/theta/theta_hat{j}``   θ̂_j, beside ``P/theta/theta{j}`` (the true θ_j)
``P/lyapunov/V``           V of (24), halved form, with the plant's true parameters
``P/lambda/lambda``        λ(t) of (12)
``P/speed/dq_norm``        ‖q̇‖, beside ``P/speed/gamma_bar`` (the bound γ̄ of A2)
``P/arm/links``            the arm (line strip base → joint 1 → … → tip)
``P/arm/reference``        the reference pose q_d (a grey ghost)
``P/arm/joints``           a URDF arm's joint origins (3D points; its links and ghost
                           are 3D line strips, its body frames ``P/arm/frames`` axes)
``P/arm/robot/...``        a URDF arm's own meshes (rerun's URDF loader), moving with q
``P/events``               why the run stopped, if it stopped early (text log)
=========================  =====================================================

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
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType, TracebackType
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

import numpy as np

from vatc.errors import VatcInputError
from vatc.model import ManipulatorModel

if TYPE_CHECKING:  # rerun is imported lazily at run time (its import is slow)
    import rerun
    import rerun.blueprint as rrb

    from vatc.cosim.master import CosimResult

TIMELINE = "sim_time"


def sim_time_ns(t: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """Sim time as whole nanoseconds: rerun truncates float seconds (1.025 s became 1.024999999)."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


APPLICATION = "vatc"
DEFAULT_PORT = 9876
FLUSH_TIMEOUT = 5.0  # s a live sink may take to deliver the last traces
PROBE_TIMEOUT = 2.0  # s to find out whether anything listens at --connect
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


def arm_points(model: ManipulatorModel, q: np.ndarray) -> np.ndarray:
    """Joint positions (K, n + 1, 2) of the arm at the angles q (K, n), base at the origin.

    Screen coordinates of rerun's 2D view (y points down), so that gravity points down.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    d = model.description
    phi = model.link_angles(q.T)  # absolute link angles, as the dynamics use them
    gamma = d.gravity_angle
    pts = np.zeros((q.shape[0], d.n + 1, 2))
    for i, link in enumerate(d.links):
        pts[:, i + 1, 0] = pts[:, i, 0] + link.l * np.sin(phi[i] - gamma)
        pts[:, i + 1, 1] = pts[:, i, 1] + link.l * np.cos(phi[i] - gamma)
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
        series("lyapunov", "V of (24), halved"),
        series("lambda", "λ(t)"),
        series("speed", "‖q̇‖ (rad/s) and γ̄"),
    ]
    return arm, joints, rest


def blueprint(
    prefixes: Sequence[str], n: int, reach: float, spatial: bool = False
) -> rrb.Blueprint:
    """One column per run; the first screen shows the arm, the joints, θ̂ and V at once."""
    import rerun.blueprint as rrb

    columns = []
    for prefix in prefixes:
        arm, joints, rest = run_views(prefix, n, reach, spatial)
        error, torque, theta, lyap, lam, speed = rest
        grid = rrb.Grid(*joints, error, torque, lam, speed, grid_columns=2)
        if len(prefixes) == 1:
            left = rrb.Vertical(arm, theta, lyap, row_shares=[2, 1, 1])
            columns.append(rrb.Horizontal(left, grid, column_shares=[2, 3]))
        else:
            top = rrb.Horizontal(arm, theta, lyap)
            columns.append(rrb.Vertical(top, grid, row_shares=[2, 3], name=prefix))
    root = columns[0] if len(columns) == 1 else rrb.Horizontal(*columns)
    return rrb.Blueprint(
        root,
        rrb.TimePanel(state="collapsed"),
        rrb.BlueprintPanel(state="hidden"),
        rrb.SelectionPanel(state="hidden"),
    )


class Recording:
    """A rerun recording with its sinks: an .rrd file, a spawned viewer, a running viewer.

    The .rrd is written to a temporary file beside the target and renamed on :meth:`close`
    (no half-written recording). Nothing is opened if no sink is asked for.
    """

    def __init__(
        self,
        *,
        rrd: str | Path | None = None,
        spawn: bool = False,
        connect: str | None = None,
        blueprint: rrb.Blueprint | None = None,
        name: str = "vatc cosim",
    ) -> None:
        self.rrd = None if rrd is None else Path(rrd)
        self.live = False  # set below once a live sink is there
        self.stream = None
        self._tmp: Path | None = None
        self._styled: set[str] = set()
        self._urdf_trees: dict = {}  # prefix -> rerun UrdfTree logged (meshes sent once)
        if self.rrd is None and not (spawn or connect):
            return
        import rerun as rr

        if self.rrd is not None:
            from vatc.outputs import output_folder

            self._tmp = output_folder("--rrd", rrd) / f".{self.rrd.name}.{os.getpid()}.tmp"
        spawn_url = f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"
        connect_sink = None
        if connect is not None and connect != (spawn_url if spawn else None):
            connect_sink = _connect_sink(rr, connect)
        self.live = bool(spawn or connect_sink is not None)
        if self.rrd is None and not self.live:  # nothing listens at --connect, no other sink
            return
        self.stream = rr.RecordingStream(APPLICATION, recording_id=str(uuid.uuid4()))
        sinks = []
        if self._tmp is not None:
            sinks.append(rr.FileSink(str(self._tmp)))
        if spawn:
            self._spawn(rr)
            sinks.append(rr.GrpcSink(spawn_url))
        if connect_sink is not None:
            sinks.append(connect_sink)
        self.stream.set_sinks(*sinks, default_blueprint=blueprint)
        self.stream.send_recording_name(name)

    def _spawn(self, rr: ModuleType) -> None:
        exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            print(
                "vatc cosim: warning: no display; the spawned viewer may not open", file=sys.stderr
            )
        try:
            rr.spawn(port=DEFAULT_PORT, connect=False, executable_path=exe, recording=self.stream)
        except Exception as err:  # a viewer that cannot start must not lose the run
            print(f"vatc cosim: warning: could not spawn the rerun viewer: {err}", file=sys.stderr)

    # -- content ---------------------------------------------------------------------------
    def style(self, prefix: str, model: ManipulatorModel, gamma_bar: float | None) -> None:
        """Static parts of one run: series names and colours, the arm's base."""
        if self.stream is None or prefix in self._styled:
            return
        import rerun as rr

        self._styled.add(prefix)
        # (entity parts, colour, legend name, line width)
        styles: list[tuple[tuple[str, ...], tuple, str, float]] = []
        for i in range(1, model.n + 1):
            c = colour(i - 1)
            styles += [
                ((f"joint{i}", "q"), c, f"q{i}", 2.0),
                ((f"joint{i}", "q_ref"), GREY, f"q_d{i}", 1.5),
                (("error", f"e{i}"), c, f"q̃{i}", 1.5),
                (("torque", f"tau{i}"), c, f"τ{i}", 1.5),
            ]
        for j, pname in enumerate(model.description.unknown, start=1):
            styles += [
                (("theta", f"theta_hat{j}"), colour(j - 1), f"θ_hat{j} ({pname})", 2.0),
                (("theta", f"theta{j}"), GREY, f"θ{j} = {pname} (true)", 1.5),
            ]
        styles += [
            (("lyapunov", "V"), colour(4), "V", 1.5),
            (("lambda", "lambda"), colour(2), "λ", 1.5),
            (("speed", "dq_norm"), colour(0), "‖q̇‖", 1.5),
        ]
        if gamma_bar is not None:
            styles.append((("speed", "gamma_bar"), GREY, "γ̄ (A2)", 1.5))
        log = self.stream.log
        for parts, c, name, width in styles:
            log(
                entity(prefix, *parts),
                rr.SeriesLines(colors=[c], names=[name], widths=[width]),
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
        scalars(entity(prefix, "lyapunov", "V"), result.V)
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

    def event(self, prefix: str, t: float, text: str, level: str = "ERROR") -> None:
        """A text-log line at sim time t (why a run stopped)."""
        if self.stream is None:
            return
        import rerun as rr

        self.stream.set_time(TIMELINE, duration=sim_time_ns(t if math.isfinite(t) else 0.0)[()])
        self.stream.log(entity(prefix, "events"), rr.TextLog(text, level=level))
        self.stream.reset_time()

    def close(self) -> None:
        """Flush every sink; move the .rrd into place."""
        if self.stream is None:
            return
        stream, self.stream = self.stream, None
        try:
            # a viewer that is not (or no longer) listening must not hang the run
            stream.flush(timeout_sec=FLUSH_TIMEOUT if self.live else 1e38)
        except RuntimeError as err:
            print(f"vatc cosim: warning: the viewer did not get everything: {err}", file=sys.stderr)
        stream.disconnect()  # closes the file sink (footer written)
        if self._tmp is not None and self.rrd is not None:
            os.replace(self._tmp, self.rrd)
            self._tmp = None

    def abort(self) -> None:
        """Drop the recording (remove the temporary .rrd)."""
        if self.stream is not None:
            try:
                self.stream.disconnect()
            except Exception:
                pass
            self.stream = None
        if self._tmp is not None and self._tmp.exists():
            self._tmp.unlink()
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


def _connect_sink(rr: ModuleType, url: str) -> rerun.GrpcSink | None:
    """The gRPC sink of ``--connect URL``, or None (with a warning) if nothing listens there.

    A malformed URL is bad input (rerun's own RuntimeError would be a traceback). The TCP
    probe is there because rerun 0.41's gRPC client, given a port where nothing listens,
    blocks ``set_sinks`` for 5 s, ``disconnect`` for 5 s more, and logs three lines of its
    own: about 11 s and four lines for a viewer that is not there, against none with it.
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
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=PROBE_TIMEOUT):
            pass
    except OSError as err:
        why = err.strerror or type(err).__name__
        print(
            f"vatc cosim: warning: no rerun viewer at {url} ({why}); not streaming there",
            file=sys.stderr,
        )
        return None
    return sink


def reach(model: ManipulatorModel) -> float:
    """The arm's reach Σ l_i (m): the half-width of the animation's view."""
    if is_spatial(model):
        from vatc.model.spatial import reach as spatial_reach

        return spatial_reach(model.description)
    return float(sum(link.l for link in model.description.links))


def send_arm_strips(
    stream: rerun.RecordingStream,
    prefix: str,
    index: list,
    strips: np.ndarray,
    ghost: np.ndarray,
    archetype: type,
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
    d = model.description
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
            tree.log_to_recording(stream)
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
    return bool(getattr(model.description, "spatial", False))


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

    fk = forward_kinematics(model.description).map(len(ns))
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
