"""Screenshots of rerun's web viewer showing today's recordings, for docs/figures/.

Run by hand (not in CI): it records the runs, serves each recording with rerun's web
viewer on 127.0.0.1, loads it in headless Chromium (software WebGL, no GPU or Vulkan
driver needed) and saves what the screen shows.

Set-up, once:

    apt-get update && apt-get install -y chromium      # as root: Debian's /usr/bin/chromium
    pip install -e '.[screenshots]'                     # Playwright (drives that browser;
                                                        # it downloads nothing)
    pip install -e '.[robots]'                          # the Panda's URDF (example-robot-data)

Then:

    python scripts/screenshots.py                   # paper, compare, panda -> docs/figures/
    python scripts/screenshots.py --only panda --out /tmp/shots

Each case: ``vatc ... --rrd FILE.rrd`` records the run; ``rerun --serve-web --bind
127.0.0.1 --web-viewer-port P --port G FILE.rrd`` serves it; Chromium loads
``http://127.0.0.1:P/?url=rerun%2Bhttp://127.0.0.1:G/proxy&renderer=webgl``. The viewer
takes 30-60 s of WebAssembly start-up in software rendering: the script waits until the
page's loading text is gone and two screenshots in a row agree (the recording loaded and
drawn), up to ``--timeout``. Then it saves ``<name>-viewer.png``.
The server (and its own ``rerun_cli/rerun`` process, which keeps a core busy after the page
closes) is stopped after each case; the cases run one at a time (the software renderer
takes a core).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = "/usr/bin/chromium"
RERUN = str(Path(sys.executable).parent / "rerun")
VIEWPORT = {"width": 1600, "height": 1000}
POLL = 2.0  # s between two screenshots compared for "drawn and settled"


@dataclass(frozen=True)
class Case:
    """One recording: the vatc arguments that write it (``{rrd}`` is its path)."""

    name: str
    args: tuple[str, ...]


CASES = {
    "cosim": Case("cosim", ("cosim", "paper", "--rrd", "{rrd}")),
    "compare": Case("compare", ("compare", "paper", "--cosim", "--rrd", "{rrd}")),
    "panda": Case("panda", ("cosim", "panda", "--rrd", "{rrd}")),
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_listening(port: int, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"rerun exited with {proc.returncode} before listening")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return
        except OSError:
            time.sleep(0.2)
    raise SystemExit(f"rerun not listening on {port} after {timeout:.0f} s")


def record(case: Case, rrd: Path) -> None:
    args = [a.replace("{rrd}", str(rrd)) for a in case.args]
    print(f"{case.name}: vatc {' '.join(args)}", flush=True)
    subprocess.run([sys.executable, "-m", "vatc", *args, "--no-progress"], check=False,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    if not rrd.is_file():
        raise SystemExit(f"{case.name}: no recording written")


def serve(rrd: Path, web: int, grpc: int) -> subprocess.Popen:
    """The web viewer and gRPC server, in a session of their own (stopped as a group)."""
    argv = [RERUN, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
            "--port", str(grpc), str(rrd)]  # fmt: skip
    return subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip


def stop(proc: subprocess.Popen) -> None:
    """The server and every process of its session (rerun_cli's own ``rerun`` too, which
    outlives its Python wrapper): SIGTERM, then SIGKILL for what is left."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            continue


def settled(page, timeout: float) -> bytes:  # noqa: ANN001 - a playwright Page
    """The screenshot once the loading text is gone and two in a row agree."""
    deadline = time.monotonic() + timeout
    page.wait_for_selector("canvas", state="attached", timeout=timeout * 1e3)
    previous = None
    while time.monotonic() < deadline:
        loading = page.evaluate(
            "() => { const t = document.getElementById('center_text');"
            " return !!t && t.offsetParent !== null && t.innerText.trim() !== ''; }"
        )
        shot = page.screenshot()
        digest = hashlib.sha256(shot).digest()
        if not loading and digest == previous:
            return shot
        previous = None if loading else digest
        page.wait_for_timeout(POLL * 1e3)
    raise SystemExit(f"the viewer did not settle within {timeout:.0f} s")


def shoot(case: Case, rrd: Path, out: Path, timeout: float) -> list[Path]:
    from playwright.sync_api import sync_playwright

    web, grpc = free_port(), free_port()
    server = serve(rrd, web, grpc)
    written = []
    try:
        wait_listening(web, server, 60)
        wait_listening(grpc, server, 60)
        url = (f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"
               "&renderer=webgl")  # fmt: skip
        with sync_playwright() as pw:
            browser = pw.chromium.launch(
                executable_path=CHROMIUM,
                headless=True,
                args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
            )
            try:
                page = browser.new_page(viewport=VIEWPORT)
                started = time.monotonic()
                page.goto(url, timeout=timeout * 1e3)
                shot = settled(page, timeout)
                print(f"{case.name}: drawn after {time.monotonic() - started:.0f} s", flush=True)
                path = out / f"{case.name}-viewer.png"
                path.write_bytes(shot)
                written.append(path)
            finally:
                browser.close()
    finally:
        stop(server)
    return written


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=sorted(CASES), action="append")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument("--timeout", type=float, default=240.0, help="s per page [240]")
    args = parser.parse_args(argv)
    if not Path(CHROMIUM).exists():
        raise SystemExit(f"no {CHROMIUM}: apt-get install -y chromium (as root)")
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="vatc-shots-") as tmp:
        for name in args.only or list(CASES):
            case = CASES[name]
            rrd = Path(tmp) / f"{name}.rrd"
            record(case, rrd)
            for path in shoot(case, rrd, args.out, args.timeout):
                print(f"wrote {path}", flush=True)


if __name__ == "__main__":
    main()
