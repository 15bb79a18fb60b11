"""The FMI 3.0 co-simulation units (issue 12 point 4): valid for fmpy, the same results as
the FMI 2.0 units bit for bit through vatc's master, misuse refused with a logged error,
FMU states replayed bit for bit, only FMI 3.0 symbols exported, glibc 2.17 baseline."""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from fmu_build_driver import run_cases

from vatc.cosim.master import Master
from vatc.fmu_build.model_description import read_built_from

sys.path.insert(0, str(Path(__file__).parent))
from fmi3_misuse_cases import DISCARD, ERROR, OK, Slave3  # noqa: E402


@pytest.mark.parametrize("role", ["controller", "plant"])
def test_fmi3_units_validate(fmi3_fmus, role):
    path = getattr(fmi3_fmus, role)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.fmiVersion == "3.0" and md.guid == fmi3_fmus.guids[role]
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    by_name = {v.name: v for v in md.modelVariables}
    if role == "controller":
        assert by_name["q"].type == "Float64" and by_name["q"].causality == "input"
        assert [int(d.start) for d in by_name["tau"].dimensions] == [2]
        assert by_name["lambda_kind"].type == "Enumeration"
        assert by_name["n_substeps"].type == "Int32"
        deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
        assert {"q", "dq", "q_ref", "dq_ref", "ddq_ref"} <= deps["tau"]
        assert deps["theta_hat"] == set()
    else:
        assert by_name["m2"].min == "0.0"
    xml = (getattr(fmi3_fmus, f"{role}_dir") / "modelDescription.xml").read_text()
    assert read_built_from(xml)["structure"]["gravity_angle"] == 0.0


def test_fmpy_simulates_the_fmi3_plant_as_the_fmi2_one(fmi3_fmus):
    r3 = simulate_fmu(str(fmi3_fmus.plant), stop_time=0.5, output_interval=1e-3)
    r2 = simulate_fmu(str(fmi3_fmus.fmi2.plant), stop_time=0.5, output_interval=1e-3)
    assert np.array_equal(r3["q"][:, 0], r2["q[1]"]) and np.array_equal(r3["dq"][:, 1], r2["dq[2]"])


def test_cosim_master_runs_fmi3_units_as_fmi2(fmi3_fmus):
    """vatc's master (as vatc cosim runs it) over the FMI 3.0 pair = over the FMI 2.0 pair."""
    sc = fmi3_fmus.scenario.replace(horizon=2.0)
    runs = []
    for c, p in ((fmi3_fmus.controller, fmi3_fmus.plant),
                 (fmi3_fmus.fmi2.controller, fmi3_fmus.fmi2.plant)):  # fmt: skip
        with Master(sc, c, p) as master:
            runs.append(master.run(progress=False))
    a, b = runs
    assert a.fault is None and b.fault is None
    assert np.array_equal(a.q, b.q) and np.array_equal(a.theta_hat, b.theta_hat)
    assert np.array_equal(a.tau, b.tau)


@pytest.fixture(scope="module")
def misuse3(fmi3_fmus) -> dict:
    return run_cases(Path(__file__).with_name("fmi3_misuse_cases.py"), fmi3_fmus.controller_dir,
                     fmi3_fmus.plant_dir)  # fmt: skip


EXPECTED = {
    "get unknown vr": (ERROR, "unknown value reference"),
    "nValues mismatch": (ERROR, "nValues"),
    "Float64 call on a Boolean": (ERROR, "not a Float64"),
    "set output tau": (ERROR, "cannot be set"),
    "set fixed parameter after init": (ERROR, "cannot be set"),
    "set time": (ERROR, "time"),
    "set NaN input": (ERROR, "not finite"),
    "negative mass": (ERROR, "outside"),
    "doStep before initialization": (ERROR, "illegal call sequence"),
    "doStep at a wrong time": (ERROR, "differs from the FMU time"),
    "doStep with a negative step": (ERROR, "positive"),
    "controller step of 1e300 s": (DISCARD, "RK4 steps of max_step"),
    "non-finite plant step": (DISCARD, "sub-step"),
    "event mode": (ERROR, "not provided"),
    "state of the other FMU": (ERROR, "another FMU"),
    "corrupted serialized state": (ERROR, "checksum"),
    "instantiate with a wrong token": (ERROR, "GUID"),
    # issue 21: what an audit with random FMI 3.0 call sequences found accepted
    "instantiate with eventModeUsed": (ERROR, "eventModeUsed = true"),
    "instantiate with a blank instance name": (ERROR, "missing instance name"),
    "doStep 0.5 s ahead from an epoch start": (ERROR, "differs from the FMU time"),
    "doStep past stopTime from an epoch start": (ERROR, "passes stopTime"),
}


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_fmi3_misuse_is_refused_and_logged(misuse3, case):
    r = misuse3[case]
    status, words = EXPECTED[case]
    assert r["status"] == status, r
    assert r["logged"] and words in r["logged"][0], r
    assert r["alive"], r


def test_fmi3_discard_respects_logging_off(misuse3):
    """With loggingOn = false a discarded step logs nothing (the same step with logging on
    is logged: "controller step of 1e300 s"); the instance stays usable."""
    r = misuse3["discard with logging off"]
    assert r["status"] == DISCARD and r["logged"] == [] and r["alive"], r


@pytest.mark.parametrize(
    "case",
    ["epoch start time, 200 steps", "retry after a discarded step",
     "get a start value in Instantiated"],
)  # fmt: skip
def test_fmi3_valid_uses_are_accepted(misuse3, case):
    """Beside the misuses: steps from t = 1e9 s on the grid t_0 + k h pass (the time slack
    allows the master's rounding), and after fmi3Discard the FMU is in Step Mode at the
    step's start, so a smaller step from there is OK (FMI 3.0; FMI 2.0 has stepFailed);
    getters answer from Instantiated on, with the start values (FMI 3.0; not FMI 2.0)."""
    r = misuse3[case]
    assert r["status"] == OK and r["logged"] == [] and r["alive"], r


def _run3(s: Slave3, t0: float, steps: int) -> list:
    out = []
    for k in range(steps):
        t = t0 + k * 1e-3
        assert s.set64(["q", "dq"], [0.9 * np.cos(t), 0.1, np.sin(3 * t), 0.0]) == OK
        assert s.step(t, 1e-3) == OK
        out.append(s.fmu.getFloat64([s.vr["tau"], s.vr["theta_hat"]], 3))
    return out


def test_fmi3_state_round_trip_bit_for_bit(fmi3_fmus):
    """Get/set and serialize/deserialize the FMU state: the replay is bit for bit, in the
    same instance and in a fresh one."""
    from fmpy.fmi3 import fmi3FMUState

    s = Slave3(fmi3_fmus.controller_dir)
    s.init()
    _run3(s, 0.0, 30)
    state = fmi3FMUState()
    assert s.call("fmi3GetFMUState", ctypes.byref(state)) == OK
    blob = s.fmu.serializeFMUState(state)
    first = _run3(s, 0.03, 40)
    assert s.call("fmi3SetFMUState", state) == OK
    assert _run3(s, 0.03, 40) == first
    other = Slave3(fmi3_fmus.controller_dir, "other")  # still instantiated
    restored = other.fmu.deserializeFMUState(blob)
    other.fmu.setFMUState(restored)  # the state carries the state machine: step mode
    assert _run3(other, 0.03, 40) == first
    other.fmu.freeFMUState(restored)
    s.fmu.freeFMUState(state)


def test_fmi3_binaries_export_only_fmi3_and_need_glibc_2_17(fmi3_fmus):
    for role in ("controller", "plant"):
        so = next((getattr(fmi3_fmus, f"{role}_dir") / "binaries").rglob("*.so"))
        assert so.parent.name.endswith("-linux")  # the FMI 3.0 platform tuple
        names = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                               text=True, check=True).stdout.split()[2::3]  # fmt: skip
        assert names and all(n.startswith("fmi3") for n in names), names
        assert {"fmi3DoStep", "fmi3InstantiateCoSimulation", "fmi3SerializeFMUState"} <= set(names)
        dyn = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True,
                             check=True).stdout  # fmt: skip
        versions = {tuple(map(int, v.split("."))) for v in re.findall(r"GLIBC_([\d.]+)", dyn)}
        assert max(versions) <= (2, 17)


def test_fmi3_sources_honour_the_function_prefix(fmi3_fmus, tmp_path):
    src = fmi3_fmus.controller_dir / "sources"
    obj = tmp_path / "c.o"
    cmd = ["cc", "-O2", "-c", "-DFMI3_FUNCTION_PREFIX=ctl_", f"-I{src}", str(src / "fmu.c"),
           "-o", str(obj)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    names = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True,
                           text=True, check=True).stdout.split()[2::3]  # fmt: skip
    assert "ctl_fmi3DoStep" in names
    assert all(n.startswith(("ctl_fmi3", "vatc_paper_controller_casadi_")) for n in names), names


def _loop3_args(fmi3_fmus, steps: int) -> list[str]:
    from harness_wiring import loop_wiring

    so = {r: str(next((getattr(fmi3_fmus, f"{r}_dir") / "binaries").rglob("*.so")))
          for r in ("controller", "plant")}  # fmt: skip
    return ["loop3", so["controller"], fmi3_fmus.guids["controller"], so["plant"],
            fmi3_fmus.guids["plant"], str(steps),
            *loop_wiring(fmi3_fmus.controller_dir, fmi3_fmus.plant_dir)]  # fmt: skip


def test_fmi3_c_master_loop_equals_the_fmi2_one(harness, fmi3_fmus):
    """The C master's FMI 3.0 closed loop (with state replay and misuse) = its FMI 2.0 loop."""
    from test_harness_valgrind import _loop_args

    runs = []
    for args in (_loop3_args(fmi3_fmus, 400), _loop_args(fmi3_fmus.fmi2, 400)):
        proc = subprocess.run([str(harness), *args], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
        runs.append(json.loads(proc.stdout))
    assert runs[0] == runs[1]


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_fmi3_valgrind_closed_loop_is_clean(harness, fmi3_fmus):
    from test_harness_valgrind import assert_valgrind_clean

    assert_valgrind_clean(harness, _loop3_args(fmi3_fmus, 1000))


@pytest.mark.parametrize("version", ["2", "3"])
def test_initial_unknowns_declare_their_dependencies(fmi3_fmus, version):
    """At initialisation the plant's q, dq depend on no input (τ is not listed: no false
    algebraic loop for an importer such as OMSimulator), only on parameters (q0, dq0 among
    them); the controller's τ depends on its inputs q, dq, q_ref, dq_ref, ddq_ref as in the
    Outputs section. Without the attribute FMI means "every known", τ included."""
    built = fmi3_fmus if version == "3" else fmi3_fmus.fmi2
    for role in ("plant", "controller"):
        md = read_model_description(str(getattr(built, role)))
        unknowns = {u.variable.name: u for u in md.initialUnknowns}
        assert unknowns and all(u.dependencies is not None for u in unknowns.values())
        outputs = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
        for name, u in unknowns.items():
            causalities = {d.causality for d in u.dependencies}
            inputs = {d.name for d in u.dependencies if d.causality == "input"}
            assert causalities <= {"input", "parameter"}, (role, name, causalities)
            assert inputs == outputs[name], name  # the inputs of its Outputs entry
            if role == "plant":
                assert inputs == set(), (name, inputs)
                q0 = {"q": "q0", "dq": "dq0"}[name.split("[")[0]]
                assert any(d.name.startswith(q0) for d in u.dependencies), name
        if role == "controller":
            tau = unknowns["tau" if version == "3" else "tau[1]"]
            blocks = {d.name.split("[")[0] for d in tau.dependencies if d.causality == "input"}
            assert blocks == {"q", "dq", "q_ref", "dq_ref", "ddq_ref"}
