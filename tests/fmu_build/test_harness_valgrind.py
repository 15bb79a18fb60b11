"""The C master (benchmarks/fmu_step_harness.c): same closed loop as through fmpy, and a
clean valgrind run (no error, no definite or indirect leak)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmu_build_driver import OK, Slave

BENCHMARKS = Path(__file__).parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
from harness_wiring import loop_wiring  # noqa: E402


def _loop_args(built, steps: int) -> list[str]:
    so = {r: next((getattr(built, f"{r}_dir") / "binaries").rglob("*.so")) for r in
          ("controller", "plant")}  # fmt: skip
    return [
        "loop", str(so["controller"]), built.guids["controller"], str(so["plant"]),
        built.guids["plant"], str(steps), *loop_wiring(built.controller_dir, built.plant_dir),
    ]  # fmt: skip


def _fmpy_loop(built, steps: int, h: float = 1e-3):
    ctrl, plant = Slave(built.controller_dir), Slave(built.plant_dir)
    ctrl.init()
    plant.init()
    n = built.scenario.model.n
    for i in range(steps):
        x = plant.get_array("q", n) + plant.get_array("dq", n)
        ctrl.set_array("q", x[:n])
        ctrl.set_array("dq", x[n:])
        plant.set_array("tau", ctrl.get_array("tau", n))
        assert ctrl.step(i * h, h) == OK and plant.step(i * h, h) == OK
    out = plant.get_array("q", n), ctrl.get_one("theta_hat[1]")
    ctrl.free()
    plant.free()
    return out


def test_harness_closed_loop_equals_fmpy(harness, paper_fmus):
    proc = subprocess.run([str(harness), *_loop_args(paper_fmus, 400)], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    q, theta = _fmpy_loop(paper_fmus, 400)
    assert res["q"] == q and res["theta_hat"] == theta  # bit for bit


def assert_valgrind_clean(harness, args: list[str]) -> None:
    """The C master under valgrind memcheck: no error, no definite or indirect leak."""
    proc = subprocess.run(
        ["valgrind", "--error-exitcode=3", "--leak-check=full",
         "--errors-for-leak-kinds=definite,indirect", "-q", str(harness), *args],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ERROR SUMMARY" not in proc.stderr or "0 errors" in proc.stderr


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_valgrind_closed_loop_is_clean(harness, paper_fmus):
    assert_valgrind_clean(harness, _loop_args(paper_fmus, 1000))


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
@pytest.mark.parametrize("version", ["2", "3"])
def test_free_instance_frees_the_states_the_importer_left(fmi3_fmus, tmp_path, version):
    """FMU states the importer did not free (taken by get, get into a given state,
    deserialize; one freed in between) are freed by FreeInstance: valgrind finds nothing
    lost (issue 21: 272 bytes were definitely lost per FMI 3.0 state)."""
    from vatc.fmu_build.builder import fmi_headers_dir

    exe = tmp_path / "unfreed_states"
    source = Path(__file__).with_name("unfreed_states.c")
    subprocess.run(["cc", "-O1", "-g", f"-I{fmi_headers_dir()}", str(source), "-o", str(exe),
                    "-ldl"], check=True, capture_output=True)  # fmt: skip
    built = fmi3_fmus if version == "3" else fmi3_fmus.fmi2
    so = next((built.controller_dir / "binaries").rglob("*.so"))
    proc = subprocess.run(
        ["valgrind", "--error-exitcode=3", "--leak-check=full",
         "--errors-for-leak-kinds=definite,indirect", "-q", str(exe), version, str(so),
         built.guids["controller"]],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "definitely lost" not in proc.stderr
