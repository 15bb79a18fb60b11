"""Sweeps on the real engine: a LocalCluster on 127.0.0.1, and a scheduler and workers
started as separate processes (``dask scheduler``, ``dask worker``), one of them killed
mid-sweep; the driver killed mid-sweep and resumed; the reproduction grid through the sweep
against the table of docs/reproduction.md."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.sweep.driver import run_sweep
from vatc.sweep.points import expand
from vatc.sweep.results import done_hashes, read_results
from vatc.sweep.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent

# 12 points of ~0.3 s each (noisy runs integrate step by step): long enough to kill mid-sweep
SLOW = """
name = "t-slow"
scenario = "paper"
set = { horizon = 1.5 }
[[axes]]
key = "gains.kp"
linspace = { start = 80.0, stop = 120.0, num = 12 }
[run]
what = "simulate"
dq_noise = 0.01
"""

FAST = """
name = "t-fast"
scenario = "paper"
set = { horizon = 0.5 }
[[axes]]
key = "gains.kv"
values = [60.0, 100.0, 140.0]
[[axes]]
key = "trajectory.amplitude"
values = [0.5, 1.0]
[run]
what = "compare"
"""


def spec_file(tmp_path: Path, text: str, name: str) -> str:
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL the process group of ``proc`` (a started scheduler, worker or driver)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def start(argv: list[str], log: Path) -> subprocess.Popen:
    handle = open(log, "w")  # noqa: SIM115 - closed with the process
    return subprocess.Popen(argv, stdout=handle, stderr=subprocess.STDOUT, start_new_session=True)


def wait_for_rows(folder: Path, count: int, timeout: float = 60.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if (folder / "parts").is_dir():
            done = len(done_hashes(folder))
            if done >= count:
                return done
        time.sleep(0.05)
    raise AssertionError(f"no {count} rows in {folder} after {timeout} s")


def test_local_cluster_two_workers_then_resume(tmp_path):
    spec = spec_file(tmp_path, FAST, "fast")
    out = tmp_path / "out"
    argv = ["sweep", spec, "--workers", "2", "--out", str(out), "--csv", "--plot", "--json"]
    result = CliRunner().invoke(main, argv)
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["ran"] == 6 and summary["ok"] == 6 and summary["workers"] == 2
    assert summary["scheduler"].startswith("tcp://127.0.0.1:")
    table = read_results(out)
    rows = table.to_pylist()
    assert [r["point"] for r in rows] == list(range(6))
    assert {r["hash"] for r in rows} == {p.hash for p in expand(load_spec(spec))}
    assert len({r["worker"] for r in rows}) == 2  # both worker processes ran points
    assert all(r["variant.iae"] > 0 and r["status"] == "ok" for r in rows)
    assert (out / "results.csv").read_text().count("\n") == 7
    assert (out / "figures" / "t-fast-heatmap.png").stat().st_size > 10_000
    assert "| 100 | 1 |" in (out / "report.md").read_text()
    again = CliRunner().invoke(main, [*argv[:-3], "--resume", "--json"])
    assert again.exit_code == 0, again.output
    data = json.loads(again.stdout)
    assert data["ran"] == 0 and data["skipped"] == 6
    refused = CliRunner().invoke(main, argv[:6])
    assert refused.exit_code == 2 and "--resume" in refused.stderr


@pytest.fixture
def scheduler(tmp_path):
    """A ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1 (killed after)."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        start(
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
            ],
            tmp_path / "scheduler.log",
        )
    ]
    try:
        for i in range(2):
            procs.append(
                start(
                    [
                        str(BIN / "dask"),
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--no-dashboard",
                        "--host",
                        "127.0.0.1",
                        "--name",
                        f"w{i}",
                    ],
                    tmp_path / f"worker{i}.log",
                )
            )
        from dask.distributed import Client

        with Client(address, timeout="20s") as client:
            client.wait_for_workers(2, timeout=30)
        yield address, procs
    finally:
        for proc in reversed(procs):
            kill_group(proc)


def test_separate_scheduler_survives_a_killed_worker(tmp_path, scheduler):
    address, procs = scheduler
    spec = spec_file(tmp_path, SLOW, "slow")
    out = tmp_path / "out"
    driver = start(
        [str(BIN / "vatc"), "sweep", spec, "--scheduler", address, "--out", str(out), "--json"],
        tmp_path / "driver.log",
    )
    try:
        wait_for_rows(out, 2)
        kill_group(procs[1])  # a worker dies mid-sweep, with whatever it was running
        assert driver.wait(timeout=120) == 0, (tmp_path / "driver.log").read_text()[-2000:]
    finally:
        kill_group(driver)
    log = (tmp_path / "driver.log").read_text()
    summary = json.loads(log[log.index("{") :])
    assert summary["ran"] == 12 and summary["error"] == 0 and summary["scheduler"] == address
    rows = read_results(out).to_pylist()
    assert [r["point"] for r in rows] == list(range(12))
    assert all(r["status"] == "ok" for r in rows)


def test_killed_driver_loses_no_finished_point(tmp_path):
    """SIGKILL of the driver (and its LocalCluster) mid-sweep; --resume runs only the rest."""
    spec = spec_file(tmp_path, SLOW, "slow")
    out = tmp_path / "out"
    argv = [str(BIN / "vatc"), "sweep", spec, "--workers", "2", "--out", str(out)]
    driver = start(argv, tmp_path / "first.log")
    try:
        wait_for_rows(out, 3)
        # the LocalCluster (driver, scheduler, nannies, workers) listens on 127.0.0.1 only
        family = psutil.Process(driver.pid)
        listening = [
            c.laddr.ip
            for proc in [family, *family.children(recursive=True)]
            for c in proc.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert len(listening) >= 5 and set(listening) == {"127.0.0.1"}, listening
    finally:
        kill_group(driver)
    before = done_hashes(out)
    assert 3 <= len(before) < 12
    resumed = subprocess.run(
        [*argv, "--resume", "--json"], capture_output=True, text=True, timeout=120
    )
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    summary = json.loads(resumed.stdout)
    assert summary["skipped"] == len(before) and summary["ran"] == 12 - len(before)
    rows = read_results(out).to_pylist()
    assert [r["point"] for r in rows] == list(range(12))
    assert {r["hash"] for r in rows} == {p.hash for p in expand(load_spec(spec))}


def _reproduce():
    path = ROOT / "scripts" / "reproduce.py"
    module_spec = importlib.util.spec_from_file_location("reproduce", path)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return module


def test_reproduction_grid_through_the_sweep_equals_the_doc(tmp_path):
    reproduce = _reproduce()
    summary = run_sweep(load_spec("reproduction-grid"), tmp_path / "grid", workers=2)
    assert summary.ran == 8
    table = reproduce.grid_table(read_results(tmp_path / "grid").to_pylist())
    doc = (ROOT / "docs" / "reproduction.md").read_text(encoding="utf-8")
    expected = re.search(r"<!-- table:grid -->\n(.*?)\n<!-- /table:grid -->", doc, re.S)
    assert table == expected.group(1)
    assert shutil.which("dask", path=str(BIN))  # the CLI the scheduler tests start


def test_sigterm_flushes_and_exits_143(tmp_path):
    """SIGTERM to the driver alone: the finished rows are written, the cluster's processes
    end with it, exit code 143."""
    spec = spec_file(tmp_path, SLOW, "slow")
    out = tmp_path / "out"
    driver = start(
        [str(BIN / "vatc"), "sweep", spec, "--workers", "1", "--out", str(out)],
        tmp_path / "term.log",
    )
    try:
        wait_for_rows(out, 1)
        children = psutil.Process(driver.pid).children(recursive=True)
        driver.send_signal(signal.SIGTERM)
        assert driver.wait(timeout=60) == 143, (tmp_path / "term.log").read_text()[-2000:]
        gone, alive = psutil.wait_procs(children, timeout=20)
        assert not alive, alive
    finally:
        kill_group(driver)
    assert "terminated; finished points are in" in (tmp_path / "term.log").read_text()
    rows = read_results(out).to_pylist()
    assert 1 <= len(rows) < 12 and all(r["status"] == "ok" for r in rows)


@pytest.mark.parametrize("dashboard", [True, False])
def test_local_cluster_http_on_a_free_loopback_port(dashboard):
    """--no-dashboard too: Dask's scheduler always serves HTTP; never on its fixed 8787."""
    from vatc.cluster import connect as _client

    client, cluster = _client(None, 1, dashboard)
    try:
        http = cluster.scheduler.http_server
        assert http.address == "127.0.0.1" and http.port not in (0, 8787)
        routes = str(cluster.scheduler.http_application.wildcard_router.rules)
        assert ("status" in routes) == (dashboard and importlib.util.find_spec("bokeh") is not None)
    finally:
        client.close()
        cluster.close()
