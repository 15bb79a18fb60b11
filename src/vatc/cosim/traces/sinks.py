"""Where the traces go: an .rrd file, a spawned viewer, a running viewer (``--connect``).

:class:`Sinks` opens them as streams of one recording and closes them: the file through a
temporary beside the target (renamed into place on close; a full disk is
:class:`~vatc.errors.VatcOutputError`), the live ones flushed for at most
:data:`FLUSH_TIMEOUT` s. A server at ``--connect`` is probed first (TCP, then the HTTP/2
opening) so that one that does not answer costs a warning, never a hang; and every call
that waits on a live server runs in a thread that is abandoned after its time-out
(:func:`_bounded`), since rerun's native calls may wait on one for ever.
"""

from __future__ import annotations

import os
import shutil
import socket
import sys
import threading
import uuid
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

from vatc.errors import VatcInputError, VatcOutputError

if TYPE_CHECKING:  # rerun is imported lazily at run time (its import is slow)
    import rerun
    import rerun.blueprint as rrb

APPLICATION = "vatc"
DEFAULT_PORT = 9876
FLUSH_TIMEOUT = 5.0  # s a live sink may take to deliver the last traces
OPEN_TIMEOUT = 5.0  # s for rerun to attach the live sinks and queue the blueprint
GRACE = 2.0  # s past rerun's own flush time-out before vatc stops waiting for it
PROBE_TIMEOUT = 2.0  # s to find out whether a gRPC server answers at --connect
SPAWN_TIMEOUT = 15.0  # s for a spawned viewer to listen
HOST = "127.0.0.1"  # what vatc starts listens here only


class Sinks:
    """The streams of one rerun recording: the .rrd file's and the live sinks' (one
    application and recording id, opened with the recording's name and ``properties``), so
    that a live server that stops reading can be given up after :data:`FLUSH_TIMEOUT`
    without holding up the file. Nothing is opened if no sink is asked for (``stream`` is
    None then).

    ``abandoned``: the live streams given up because their server stopped reading (at the
    opening or at the last flush). They are
    never dropped (dropping or disconnecting one waits for the server without end): this
    list holds them while the sinks live, and each also holds one extra reference that
    nothing releases, so that neither the garbage collector nor the interpreter's teardown
    runs its ``__del__`` (:meth:`abandon`).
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
        self.stream: Streams | None = None
        self.abandoned: list[object] = []
        self._file = None
        self._live = None
        self._tmp: Path | None = None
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
            sink = connect_sink(rr, connect)
            if sink is not None:
                live_sinks.append(sink)
        self.live = bool(live_sinks)
        if self.rrd is None and not self.live:  # nothing answers at --connect, no other sink
            return
        recording_id = str(uuid.uuid4())
        streams = []
        if self._tmp is not None:
            file = self._file = rr.RecordingStream(APPLICATION, recording_id=recording_id)
            sink = rr.FileSink(str(self._tmp))
            try:
                # bounded: on a nearly full disk rerun's set_sinks can wait for its file
                # writer without end (seen with 60 KiB left)
                opened = _bounded(
                    lambda: file.set_sinks(sink, default_blueprint=blueprint), OPEN_TIMEOUT
                )
                if opened:
                    file.send_recording_name(name)
            except RuntimeError:  # the file sink cannot write its header (a full disk)
                if not _disk_full(self._tmp):
                    raise
                opened = False
            if not opened:
                reason = (
                    "No space left on device"
                    if _disk_full(self._tmp)
                    else f"rerun did not open the file within {OPEN_TIMEOUT:g} s"
                )
                # rerun may still hold the stream: never dropped (abandon), the file removed
                self._file = None
                self.abandon(file)
                self.abort()
                raise VatcOutputError("--rrd", self.rrd, f"{reason}; the recording was not saved")
            streams.append(self._file)
        if live_sinks:
            self._live = self._open_live(rr, recording_id, live_sinks, blueprint)
            self.live = self._live is not None
            if self._live is not None:
                streams.append(self._live)
        if not streams:  # the live sinks did not open, and there is no file
            return
        self.stream = Streams(streams)
        self.stream.send_recording_name(name)
        for key, values in (properties or {}).items():
            self.property(key, values)

    def _open_live(
        self,
        rr: ModuleType,
        recording_id: str,
        sinks: list,
        blueprint: rrb.Blueprint | None,
    ) -> rerun.RecordingStream | None:
        """The live stream with ``sinks`` attached and the blueprint queued as the default,
        or None (one warning line, the stream abandoned) if rerun has not done so within
        :data:`OPEN_TIMEOUT` s.

        The blueprint is sent after ``set_sinks``, not given to it: rerun's ``set_sinks``
        then waits until the server has taken the blueprint, without end for a server that
        answers the HTTP/2 hello and reads nothing (docs/cosim.md, "Known limits")."""
        live = rr.RecordingStream(APPLICATION, recording_id=recording_id)

        def attach() -> None:
            live.set_sinks(*sinks)
            if blueprint is not None:  # queued: like set_sinks' default_blueprint
                live.send_blueprint(blueprint, make_active=False, make_default=True)

        if _bounded(attach, OPEN_TIMEOUT):
            return live
        _warn(
            f"the rerun server did not take the stream's opening within {OPEN_TIMEOUT:g} s; "
            "not streaming there"
        )
        self.abandon(live)
        return None

    def property(self, key: str, values: dict) -> None:
        """A recording property (``/__properties/<key>``): plain values, None left out."""
        if self.stream is None:
            return
        import rerun as rr

        kept = {k: v for k, v in values.items() if v is not None}
        if kept:
            self.stream.send_property(key, rr.AnyValues(**kept))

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
        if live is not None and not self._let_go(live):
            _warn(
                f"the rerun server did not take the traces within {FLUSH_TIMEOUT:g} s; "
                "gave up streaming (local outputs are complete)"
            )

    def _let_go(self, live: rerun.RecordingStream) -> bool:
        """Flush the live stream for at most :data:`FLUSH_TIMEOUT` s and disconnect it;
        False (the stream abandoned) if that failed or did not end in time."""

        def finish() -> None:
            live.flush(timeout_sec=FLUSH_TIMEOUT)
            live.disconnect()

        try:
            if _bounded(finish, FLUSH_TIMEOUT + GRACE):
                return True
        except Exception:  # rerun's own flush time-out (RuntimeError), a broken connection
            pass
        self.abandon(live)
        return False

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
        file, self._file = self._file, None
        if file is not None:
            try:
                file.flush(timeout_sec=FLUSH_TIMEOUT)
                file.disconnect()
            except Exception:
                self.abandon(file)
        live, self._live = self._live, None
        if live is not None:
            self._let_go(live)
        if self._tmp is not None:
            from vatc.outputs import discard

            discard(self._tmp)  # removed and unregistered (it came from temporary_beside)
        self._tmp = None

    def abandon(self, stream: object) -> None:
        """Give up a live stream whose server stopped reading, and never drop it: kept in
        :attr:`abandoned`, plus one reference that nothing releases (not even the
        interpreter's teardown, which would run its ``__del__`` and wait), and rerun's flush
        at exit is skipped (it would wait too)."""
        import ctypes

        import rerun as rr

        self.abandoned.append(stream)
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(stream))
        rr.unregister_shutdown()


def _bounded(call: Callable[[], None], timeout: float) -> bool:
    """Run ``call`` in a daemon thread and wait at most ``timeout`` s: True once it returned
    (its exception raised here), False if it still runs. rerun's native calls release the
    GIL while they wait, so the thread can be left waiting for a server that reads nothing;
    the caller then abandons the stream it works on (:meth:`Sinks.abandon`)."""
    raised: list[BaseException] = []

    def run() -> None:
        try:
            call()
        except BaseException as err:  # handed to the waiting thread
            raised.append(err)

    worker = threading.Thread(target=run, name="vatc-rerun-live", daemon=True)
    worker.start()
    worker.join(timeout)
    if worker.is_alive():
        return False
    if raised:
        raise raised[0]
    return True


def _warn(text: str) -> None:
    """One warning line of the live sinks on stderr."""
    print(f"vatc cosim: warning: {text}", file=sys.stderr)


def _disk_full(path: Path) -> bool:
    """Whether the filesystem of ``path`` has no room left (the .rrd writer then stopped)."""
    try:
        st = os.statvfs(path.parent)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 4096


class Streams:
    """The same calls on every stream of one recording (the file's and the live one)."""

    def __init__(self, streams: list) -> None:
        self.streams = streams

    def __getattr__(self, name: str) -> Callable:
        calls = [getattr(stream, name) for stream in self.streams]

        def fan_out(*args: object, **kwargs: object) -> None:
            for call in calls:
                call(*args, **kwargs)

        return fan_out


# -- the live viewer ------------------------------------------------------------------------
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


# -- probing a server at --connect ----------------------------------------------------------
#: the client's opening of an HTTP/2 connection (gRPC runs on it): the preface and an empty
#: SETTINGS frame; a server answers with its own SETTINGS frame (RFC 9113, section 3.4)
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])


def probe(host: str, port: int, speaks_h2: bool) -> str | None:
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


def connect_sink(rr: ModuleType, url: str) -> rerun.GrpcSink | None:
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
    problem = probe(parts.hostname, parts.port, speaks_h2=url.startswith("rerun+http://"))
    if problem is not None:
        _warn(f"no rerun viewer at {url} ({problem}); not streaming there")
        return None
    return sink
