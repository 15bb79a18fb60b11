"""``vatc cosim --connect``: the traces streamed to a real rerun gRPC server, read back.

The server is rerun 0.41's own CLI, headless: ``rerun --bind 127.0.0.1 --port P --save F``
hosts the gRPC endpoint that ``--connect`` streams to and writes every message it receives
to F (no viewer, no GPU). Loopback only; the port is found by binding to port 0 first.
"""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.cosim.master import CHUNK
from vatc.simulation.results import read_csv

HOST = "127.0.0.1"
START_TIMEOUT = 10.0  # s for the server to listen
SAVE_TIMEOUT = 10.0  # s for what vatc sent to reach the server's file
LIFETIME = 120  # s the server may live at most
HORIZON = 2.5  # s: 2501 rows, so three live chunks of the master (1000, 1000, 501)
ROWS = 2501
# entities checked value by value against the CSV column of the same run
MATCHED = [
    ("/joint1/q", "q[1]"),
    ("/torque/tau2", "tau[2]"),
    ("/theta/theta_hat1", "theta_hat[1]"),
    ("/lyapunov/V", "V"),
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def _rerun_exe() -> Path:
    """The rerun binary itself (not the Python wrapper script, which would hide signals)."""
    rerun_cli = pytest.importorskip("rerun_cli")
    exe = Path(rerun_cli.__file__).with_name("rerun")
    if not exe.is_file():
        pytest.skip(f"no rerun binary at {exe}")
    return exe


class SavingServer:
    """A headless rerun gRPC server on 127.0.0.1 that saves what it receives to an .rrd."""

    def __init__(self, folder: Path):
        self.port = _free_port()
        self.url = f"rerun+http://{HOST}:{self.port}/proxy"
        self.saved = folder / "received.rrd"
        self.log = folder / "server.log"
        argv = [_rerun_exe(), "--bind", HOST, "--port", str(self.port), "--save", self.saved]
        if shutil.which("timeout"):  # a hard bound even if pytest itself is killed
            argv = ["timeout", "--kill-after=5", str(LIFETIME), *argv]
        with self.log.open("w") as log:
            self.proc = subprocess.Popen(
                argv,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        deadline = time.monotonic() + START_TIMEOUT
        while True:
            if self.proc.poll() is not None:
                raise AssertionError(f"rerun server exited: {self.log.read_text()}")
            try:
                socket.create_connection((HOST, self.port), timeout=0.2).close()
                return
            except OSError:
                if time.monotonic() > deadline:
                    self.kill()
                    raise AssertionError(
                        f"rerun server not listening: {self.log.read_text()}"
                    ) from None
                time.sleep(0.05)

    def received(self, rrd_rows, wait_for: list[str]) -> dict[str, int]:
        """Rows per entity in the saved file, once every ``wait_for`` entity has ROWS (bounded).

        The server writes what it got asynchronously, so poll; then stop it and read again.
        """
        deadline = time.monotonic() + SAVE_TIMEOUT
        while time.monotonic() < deadline:
            try:
                rows = _quiet(rrd_rows, self.saved)
            except Exception:  # not there yet, or a message half-written
                rows = {}
            if all(rows.get(path, 0) >= ROWS for path in wait_for):
                break
            time.sleep(0.1)
        self.kill()
        return _quiet(rrd_rows, self.saved)

    def kill(self) -> None:
        """Ctrl-C (the server writes each message as it comes), then SIGKILL if need be."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


def _quiet(read, path: Path):
    """A file saved from a stream has no footer: rerun's reader warns, then scans it whole."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read(path)


def _scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time in s, value) of a scalar entity, in the order the rows were received."""
    times, values = [], []
    for batch in _batches(path, entity):
        times.append(batch.column("sim_time").cast("int64").to_numpy() * 1e-9)
        values.append(batch.column("Scalars:scalars").flatten().to_numpy())
    return np.concatenate(times), np.concatenate(values)


def _batches(path: Path, entity: str) -> list:
    """The non-static chunks of ``entity`` as Arrow record batches, in the file's order."""
    from rerun.chunk import RrdReader

    chunks = _quiet(lambda p: list(RrdReader(p).stream()), path)
    return [c.to_record_batch() for c in chunks if c.entity_path == entity and not c.is_static]


def _recordings(path: Path) -> list[tuple[str, str]]:
    """(application id, recording id) of each recording in the file."""
    from rerun.chunk import RrdReader

    stores = _quiet(lambda p: RrdReader(p).recordings(), path)
    return [(s.application_id, s.recording_id) for s in stores]


@pytest.fixture
def server(tmp_path):
    srv = SavingServer(tmp_path)
    yield srv
    srv.kill()


@pytest.fixture(scope="module")
def streamed_toml(tmp_path_factory) -> Path:
    """The paper scenario over HORIZON s (the FMUs of the paper build serve it)."""
    from vatc.scenarios import scenario_text

    _, text = scenario_text("paper")
    path = tmp_path_factory.mktemp("cosim-connect") / "streamed.toml"
    path.write_text(text.replace("horizon = 10.0", f"horizon = {HORIZON}"), encoding="utf-8")
    return path


def _cosim(fmus, *args):
    argv = ["cosim", *map(str, args), "--controller", fmus.controller, "--plant", fmus.plant]
    return CliRunner().invoke(main, [*map(str, argv), "--json", "--no-progress"])


@dataclass
class _Finished:
    exit_code: int
    stdout: str
    stderr: str

    @property
    def output(self) -> str:
        return self.stdout + self.stderr


def _cosim_process(fmus, *args, timeout: float = 90.0) -> _Finished:
    """``_cosim`` as the venv's own ``vatc`` process, killed after ``timeout`` s."""
    vatc = Path(sys.executable).parent / "vatc"
    argv = [str(vatc), "cosim", *map(str, args), "--controller", str(fmus.controller),
            "--plant", str(fmus.plant), "--json", "--no-progress"]  # fmt: skip
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    return _Finished(proc.returncode, proc.stdout, proc.stderr)


def test_connect_streams_every_row_to_the_server(
    tmp_path, server, fmus, streamed_toml, series, rrd_rows
):
    csv = tmp_path / "run.csv"
    res = _cosim(fmus, streamed_toml, "--connect", server.url, "--csv", csv)
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["steps"] == ROWS - 1
    assert "warning" not in res.stderr, res.stderr
    rows = server.received(rrd_rows, series)
    for path in series:
        assert rows.get(path) == ROWS, (path, rows.get(path))
    assert "/events" not in rows  # the run did not stop early
    # streamed while the loop ran: one chunk per CHUNK steps of the master, then the rest
    sizes = [b.num_rows for b in _batches(server.saved, "/joint1/q")]
    assert sizes == [CHUNK, CHUNK, ROWS - 2 * CHUNK]
    # what the server holds is the run itself: the CSV's columns, row for row, on the grid
    data = read_csv(csv)
    for entity, column in MATCHED:
        t, values = _scalars(server.saved, entity)
        # sim_time is sent as whole ns (float seconds would be truncated: 1.024999999 s)
        np.testing.assert_allclose(t, np.arange(ROWS) * 1e-3, rtol=0, atol=1e-12)  # whole ns
        assert np.all(np.diff(t) > 0.999e-3), entity  # no row twice at a chunk's edge
        np.testing.assert_allclose(values, data[column], rtol=1e-12, atol=0, err_msg=entity)
    from rerun.chunk import RrdReader

    blueprints = _quiet(lambda path: RrdReader(path).blueprints(), server.saved)
    assert blueprints, "the blueprint reached the server too"
    assert [app for app, _ in _recordings(server.saved)] == ["vatc"]


def test_connect_and_rrd_get_the_same_recording(
    tmp_path, server, fmus, streamed_toml, series, rrd_rows
):
    rrd = tmp_path / "run.rrd"
    res = _cosim(fmus, streamed_toml, "--connect", server.url, "--rrd", rrd)
    assert res.exit_code == 0, res.output
    received = server.received(rrd_rows, series)
    saved = rrd_rows(rrd)
    assert received == saved
    assert all(saved[path] == ROWS for path in series)
    # one stream with two sinks: the same recording id in both
    assert _recordings(server.saved) == _recordings(rrd)
    t_file, v_file = _scalars(rrd, "/lyapunov/V")
    t_live, v_live = _scalars(server.saved, "/lyapunov/V")
    np.testing.assert_array_equal(t_live, t_file)
    np.testing.assert_array_equal(v_live, v_file)


def test_connect_where_nothing_listens_warns_and_keeps_the_traces(
    tmp_path, fmus, short_toml, series, rrd_rows
):
    """Connection refused: one warning line, no stream, the CSV and .rrd still written."""
    url = f"rerun+http://{HOST}:{_free_port()}/proxy"
    csv, rrd = tmp_path / "run.csv", tmp_path / "run.rrd"
    res = _cosim(fmus, short_toml, "--connect", url, "--csv", csv, "--rrd", rrd)
    assert res.exit_code == 0, res.output
    assert res.stderr.strip().splitlines() == [
        f"vatc cosim: warning: no rerun viewer at {url} (Connection refused); not streaming there"
    ]
    assert len(read_csv(csv)["time"]) == 501
    rows = rrd_rows(rrd)
    assert all(rows[path] == 501 for path in series)


@pytest.mark.parametrize(
    "url, why",
    [
        ("http://127.0.0.1:9876/proxy", "'http://127.0.0.1:9876/proxy'"),
        ("rerun+http://127.0.0.1:99999/proxy", "invalid port number"),
        ("rerun+http://127.0.0.1:9876/viewer", "Unexpected URI"),
    ],
)
def test_bad_connect_url_is_one_line_and_exit_2(tmp_path, fmus, short_toml, url, why):
    csv = tmp_path / "run.csv"
    res = _cosim(fmus, short_toml, "--connect", url, "--csv", csv)
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("vatc: error: --connect: expected a rerun gRPC URL like ")
    assert why in lines[0]
    assert not csv.exists()


class SilentServer:
    """A TCP server on 127.0.0.1 that accepts connections and never reads from them.

    ``answer``: first send the server's HTTP/2 SETTINGS frame (so that the client believes
    the connection is up), then go silent. Bounded: the thread stops itself after
    ``LIFETIME`` s, and :meth:`close` stops it at once.
    """

    def __init__(self, answer: bool):
        import threading

        self.sock = socket.socket()
        self.sock.bind((HOST, 0))
        self.sock.listen(4)
        self.sock.settimeout(0.2)
        self.url = f"rerun+http://{HOST}:{self.sock.getsockname()[1]}/proxy"
        self.answer = answer
        self.accepted: list[socket.socket] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        deadline = time.monotonic() + LIFETIME
        while not self.stop.is_set() and time.monotonic() < deadline:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.accepted.append(conn)
            if self.answer:
                conn.sendall(bytes([0, 0, 0, 4, 0, 0, 0, 0, 0]))  # SETTINGS, empty

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5)
        for conn in self.accepted:
            conn.close()
        self.sock.close()


@pytest.mark.parametrize("answer", [False, True], ids=["never-answers", "stalls-after-hello"])
def test_connect_to_a_server_that_never_reads_is_bounded(
    tmp_path, fmus, short_toml, series, rrd_rows, answer
):
    """One warning line, exit 0 and complete local outputs within seconds, never a hang.

    Run as a process with a hard time limit, once: a hang fails the test rather than
    pytest. Before the live sink was opened without its blueprint (sinks._open_live),
    rerun's native ``set_sinks`` blocked for good here in most runs of the stalled case;
    the elapsed-time bound below includes the process's start-up.
    """
    csv, rrd = tmp_path / "run.csv", tmp_path / "run.rrd"
    server = SilentServer(answer)
    try:
        start = time.monotonic()
        res = _cosim_process(fmus, short_toml, "--connect", server.url, "--csv", csv,
                             "--rrd", rrd, timeout=45.0)  # fmt: skip
        elapsed = time.monotonic() - start
    except subprocess.TimeoutExpired:
        pytest.fail("vatc cosim --connect to a stalled server hung (killed after 45 s)")
    finally:
        server.close()
    assert res.exit_code == 0, res.output
    assert server.accepted, "vatc did connect"
    assert elapsed < 15.0  # the probe (2 s) or the flush timeout (5 s), plus the run
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.startswith("vatc")]
    if answer:  # the probe passes, the stream stalls: given up at the flush timeout
        assert lines == [
            "vatc cosim: warning: the rerun server did not take the traces within 5 s; "
            "gave up streaming (local outputs are complete)"
        ]
    else:
        assert lines == [
            f"vatc cosim: warning: no rerun viewer at {server.url} (no answer within 2 s); "
            "not streaming there"
        ]
    assert len(read_csv(csv)["time"]) == 501
    rows = rrd_rows(rrd)
    assert all(rows[path] == 501 for path in series)
