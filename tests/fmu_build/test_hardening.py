"""Standard behaviour and hardening of the FMI 2.0 units (issue 12 point 2, issue 15 points
1-3): status kinds, stopTime, physical bounds, bounded steps, states that cannot be
confused, checksummed serialized states."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from fmpy.fmi2 import fmi2FMUstate
from fmu_build_driver import DISCARD, ERROR, OK, Slave, status_of

FMI2_DO_STEP_STATUS, FMI2_PENDING_STATUS, FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 0, 1, 2, 3


def _messages(*slaves: Slave) -> str:
    """The log messages of ``slaves`` (fmpy's logger proxy reports every instance's messages to
    the callbacks of the last one created)."""
    return " | ".join(m for s in slaves for _, _, m in s.messages)


@pytest.mark.parametrize("role", ["controller", "plant"])
def test_unavailable_status_kinds_are_discard_and_the_instance_stays_usable(paper_fmus, role):
    s = Slave(getattr(paper_fmus, f"{role}_dir"))
    s.init()
    assert s.step(0.0, 1e-3) == OK
    status = ctypes.c_int()
    real, boolean, integer = ctypes.c_double(), ctypes.c_int(), ctypes.c_int()
    f = s.fmu
    calls = [
        (f.fmi2GetStatus, FMI2_DO_STEP_STATUS, status),
        (f.fmi2GetIntegerStatus, FMI2_LAST_SUCCESSFUL_TIME, integer),
        (f.fmi2GetRealStatus, FMI2_PENDING_STATUS, real),
        (f.fmi2GetBooleanStatus, FMI2_DO_STEP_STATUS, boolean),
    ]
    for fn, kind, out in calls:
        assert status_of(fn, s.c, kind, ctypes.byref(out)) == DISCARD
    assert "not provided" in _messages(s)
    assert status_of(f.fmi2GetRealStatus, s.c, FMI2_LAST_SUCCESSFUL_TIME, ctypes.byref(real)) == OK
    assert real.value == 1e-3
    assert status_of(f.fmi2GetBooleanStatus, s.c, FMI2_TERMINATED, ctypes.byref(boolean)) == OK
    assert s.step(1e-3, 1e-3) == OK  # still in stepComplete
    s.free()


def test_stop_time_is_honoured(paper_fmus):
    s = Slave(paper_fmus.plant_dir)
    s.fmu.setupExperiment(startTime=0.0, stopTime=0.003)
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    assert s.step(0.0, 1e-3) == OK and s.step(1e-3, 2e-3) == OK  # exactly to stopTime
    s.free()
    s = Slave(paper_fmus.plant_dir)
    s.fmu.setupExperiment(startTime=0.0, stopTime=0.003)
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    assert s.step(0.0, 4e-3) == ERROR
    assert "passes stopTime" in _messages(s)
    s.free()


def test_steps_from_an_epoch_start_time_pass(paper_fmus):
    """From t = 1e9 s (epoch seconds) the grid t_0 + k h of a master passes, to stopTime
    exactly: the time checks allow its rounding (ulps of t, 1.2e-7 s there), not 0.5 s."""
    t0, h = 1.0e9, 1e-3
    s = Slave(paper_fmus.plant_dir)
    s.init(start_time=t0, stop_time=t0 + 0.2)
    assert all(s.step(t0 + k * h, h) == OK for k in range(200)), _messages(s)
    s.free()


@pytest.mark.parametrize(
    ("role", "name", "value"),
    [("plant", "m2", -10.0), ("plant", "l2", -1.0), ("plant", "I1", -1e-9),
     ("controller", "kp", -5.0), ("controller", "gamma[1]", -1.0),
     ("controller", "m1", -1.0), ("plant", "max_step", 0.0)],
)  # fmt: skip
def test_parameters_outside_physical_bounds_are_refused(paper_fmus, role, name, value):
    s = Slave(getattr(paper_fmus, f"{role}_dir"))
    assert s.vars[name].min is not None  # declared in modelDescription.xml
    assert s.set_one(name, value) == ERROR
    assert f"{name} (vr" in _messages(s) and "outside" in _messages(s)
    s.free()
    s = Slave(getattr(paper_fmus, f"{role}_dir"))
    assert s.set_one(name, float(s.vars[name].min)) == OK  # the bound itself is allowed
    s.free()


def test_controller_refuses_a_step_beyond_its_bound(paper_fmus):
    """h = 1e300 needs more RK4 steps of max_step than allowed: fmi2Discard, θ̂ unchanged."""
    s = Slave(paper_fmus.controller_dir)
    s.init()
    s.set_array("q", [0.3, 0.1])
    before = s.get_array("theta_hat", 1) + s.get_array("tau", 2)
    assert s.step(0.0, 1e300) == DISCARD
    assert "RK4 steps of max_step" in _messages(s)
    assert s.get_array("theta_hat", 1) + s.get_array("tau", 2) == before
    s.free()


def test_controller_never_returns_ok_with_absurd_outputs(paper_fmus):
    """A step at the bound whose θ̂ leaves any physical range is discarded; τ from absurd
    inputs is an error when read, never a value."""
    s = Slave(paper_fmus.controller_dir)
    s.init(max_step=1.0)
    s.set_values({"q_ref[1]": 0.5, "q[1]": 1e9, "dq[1]": 1e9})  # Φ(q_d) ≠ 0, s ~ 1e10
    assert s.step(0.0, 10.0) == DISCARD  # 10 s extrapolated: θ̂ beyond 1e12
    assert "theta_hat[1]" in _messages(s)
    s.free()
    s = Slave(paper_fmus.controller_dir)
    s.init()
    assert s.set_values({"q[1]": 1e200}) is None
    tau = (ctypes.c_double * 1)()
    vr = (ctypes.c_uint * 1)(s.vr("tau[1]"))
    assert status_of(s.fmu.fmi2GetReal, s.c, vr, 1, tau) == ERROR
    assert "tau[1]" in _messages(s)
    s.free()


def _state_pair(paper_fmus):
    c, p = Slave(paper_fmus.controller_dir, "c"), Slave(paper_fmus.plant_dir, "p")
    for s in (c, p):
        s.init()
        assert s.step(0.0, 1e-3) == OK
    return c, p


def test_states_of_the_other_fmu_are_refused(paper_fmus):
    c, p = _state_pair(paper_fmus)
    cs, ps = c.fmu.getFMUstate(), p.fmu.getFMUstate()
    assert status_of(p.fmu.fmi2SetFMUstate, p.c, cs) == ERROR
    assert "another FMU" in _messages(c, p)
    assert status_of(c.fmu.fmi2SetFMUstate, c.c, ps) == ERROR  # the plant's block is smaller
    assert _messages(c, p).count("another FMU") == 2
    size = ctypes.c_size_t()
    assert status_of(c.fmu.fmi2SerializedFMUstateSize, c.c, ps, ctypes.byref(size)) == ERROR
    c.fmu.setFMUstate(cs)  # its own state restores it from the error state
    p.fmu.setFMUstate(ps)
    assert c.step(1e-3, 1e-3) == OK and p.step(1e-3, 1e-3) == OK
    c.fmu.freeFMUstate(cs)
    p.fmu.freeFMUstate(ps)
    c.free()
    p.free()


@pytest.mark.parametrize("where", ["payload", "header size", "checksum"])
def test_corrupted_serialized_states_are_refused(paper_fmus, where):
    c, _p = _state_pair(paper_fmus)
    state = c.fmu.getFMUstate()
    blob = bytearray(c.fmu.serializeFMUstate(state))
    k = {"payload": len(blob) - 20, "header size": 8 + 40, "checksum": 8 + 40 + 8}[where]
    blob[k] ^= 0x01
    out = fmi2FMUstate()
    buf = ctypes.create_string_buffer(bytes(blob), len(blob))
    assert status_of(c.fmu.fmi2DeSerializeFMUstate, c.c, buf, len(blob), ctypes.byref(out)) == ERROR
    assert not out.value
    assert "corrupt" in _messages(c, _p) or "does not belong" in _messages(c, _p)
    c.fmu.freeFMUstate(state)
    c.free()
    _p.free()


def test_plant_accuracy_does_not_depend_on_the_communication_step(paper_fmus):
    """τ held at a value, 0.96 s: a 16 ms communication step is cut into RK4 steps of at
    most max_step (0.25 ms), so q(T) equals the 1 ms result to round-off; a single RK4 step
    per 16 ms (max_step = 1 s) is far worse."""
    sc = paper_fmus.scenario
    tau = [30.0, -8.0]

    def final(h: float, **params) -> np.ndarray:
        s = Slave(paper_fmus.plant_dir)
        s.init(**params)
        s.set_array("tau", tau)
        steps = int(round(0.96 / h))
        for k in range(steps):
            assert s.step(k * h, h) == OK
        out = np.array(s.get_array("q", 2) + s.get_array("dq", 2))
        s.free()
        return out

    from test_plant_fmu import _cvodes_step, _plant_params

    d = sc.plant_model()
    x0 = np.array(list(sc.q0) + list(sc.dq0))
    exact = _cvodes_step(d, _plant_params(d), x0, tau, 0.0, 0.96, [0.0, 0.0], 0.0)
    fine, coarse = final(1e-3), final(16e-3)
    one_step = final(16e-3, max_step=1.0)
    err_fine, err_coarse = np.abs(fine - exact).max(), np.abs(coarse - exact).max()
    assert err_fine < 1e-8 and err_coarse < 1e-8, (err_fine, err_coarse)
    assert np.abs(coarse - fine).max() < 1e-11
    assert np.abs(one_step - exact).max() > 1e3 * err_coarse


def test_rk4_step_count_does_not_depend_on_how_the_master_rounds_its_time(paper_fmus):
    """libcosim keeps time in nanoseconds and passes h = t_(k+1) − t_k of the two rounded
    time points: from 128.016 s to 128.032 s on a 16 ms grid that is 0.016 + 1.96e-14 s,
    1.2e-12 more than the nominal step. Cut by max_step = 16 ms, it is still one RK4 step
    (before the fix, two: the plant then differed from the nominal step's by 7.5e-9, the
    libcosim run of docs/cosim.md by 1.4e-11 of q's peak)."""
    ns = 16_000_000
    t0, t1 = 8001 * ns / 1e9, 8002 * ns / 1e9
    h = 16e-3
    assert (t1 - t0) / h - 1 > 1e-12

    def step(size: float, **params) -> np.ndarray:
        s = Slave(paper_fmus.plant_dir)
        s.init(start_time=t0, max_step=h, **params)
        s.set_array("tau", [30.0, -8.0])
        assert s.step(t0, size) == OK, _messages(s)
        out = np.array(s.get_array("q", 2) + s.get_array("dq", 2))
        s.free()
        return out

    nominal = step(h)
    assert np.abs(step(t1 - t0) - nominal).max() < 1e-11
    assert np.abs(step(h, n_substeps=2) - nominal).max() > 1e-10  # two RK4 steps would show
