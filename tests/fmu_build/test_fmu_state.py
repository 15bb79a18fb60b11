"""fmi2Get/SetFMUstate and (de)serialization round-trip bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from fmu_build_driver import ERROR, OK, Slave, status_of

OUTPUTS = {
    "controller": ["tau[1]", "tau[2]", "theta_hat[1]", "e[1]", "s[2]", "lambda"],
    "plant": ["q[1]", "q[2]", "dq[1]", "dq[2]"],
}


def _run(slave: Slave, t0: float, steps: int, h: float, inputs: dict, role: str) -> list:
    trace = []
    for k in range(steps):
        t = t0 + k * h
        for name, f in inputs.items():
            slave.set_one(name, f(t))
        trace.append(slave.get(*OUTPUTS[role]))
        assert slave.step(t, h) == OK
    trace.append(slave.get(*OUTPUTS[role]))
    return trace


@pytest.mark.parametrize("role", ["controller", "plant"])
def test_get_set_and_serialize_round_trip(paper_fmus, role):
    d = paper_fmus.controller_dir if role == "controller" else paper_fmus.plant_dir
    inputs = (
        {"q[1]": lambda t: 0.9 * np.cos(t), "dq[2]": lambda t: np.sin(3 * t)}
        if role == "controller"
        else {"tau[1]": lambda t: 20 * np.cos(5 * t), "tau[2]": lambda t: -5.0 + t}
    )
    h = 1e-3
    a = Slave(d)
    a.init()
    _run(a, 0.0, 30, h, inputs, role)
    state = a.fmu.getFMUstate()
    blob = a.fmu.serializeFMUstate(state)
    first = _run(a, 30 * h, 40, h, inputs, role)
    a.fmu.setFMUstate(state)  # back to t = 30 h
    again = _run(a, 30 * h, 40, h, inputs, role)
    assert again == first  # bit for bit

    b = Slave(d, instance_name="other")  # a fresh instance, still in "instantiated"
    restored = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(restored)  # the state carries the state machine: step complete at 30 h
    assert _run(b, 30 * h, 40, h, inputs, role) == first
    b.fmu.freeFMUstate(restored)

    # a state of the other FMU (different GUID) is refused
    bad = bytearray(blob)
    bad[10] ^= 0x5A
    c = Slave(d, instance_name="third")
    from ctypes import byref, create_string_buffer

    from fmpy.fmi2 import fmi2FMUstate

    st = fmi2FMUstate()
    buf = create_string_buffer(bytes(bad), len(bad))
    assert status_of(c.fmu.fmi2DeSerializeFMUstate, c.c, buf, len(bad), byref(st)) == ERROR
    assert any("does not belong" in m for _, _, m in c.messages)
    a.fmu.freeFMUstate(state)
    for s in (a, b, c):
        s.free()


def test_restore_from_error_state(paper_fmus):
    """After an fmi2Error the instance can go on from a state saved before (FMI 2.0 2.1.3)."""
    s = Slave(paper_fmus.plant_dir)
    s.init()
    assert s.step(0.0, 1e-3) == OK
    state = s.fmu.getFMUstate()
    assert s.step(5.0, 1e-3) == ERROR  # wrong time: error state
    assert s.set_one("tau[1]", 1.0) == ERROR  # nothing but getters, reset, FMU state
    s.fmu.setFMUstate(state)
    assert s.set_one("tau[1]", 1.0) == OK
    assert s.step(1e-3, 1e-3) == OK
    s.fmu.freeFMUstate(state)
    s.free()
