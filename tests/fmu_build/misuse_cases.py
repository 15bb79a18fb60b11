"""Misuse of the FMUs through fmpy's low-level FMU2Slave calls, run in a subprocess.

``python misuse_cases.py CONTROLLER_DIR PLANT_DIR`` prints one JSON object per line:
{"case", "status", "logged" (the error message, if any), "alive" (a getter still works)}.
A crash would end the process early: the test then sees missing cases and a bad exit code.
"""

from __future__ import annotations

import ctypes
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from fmpy.fmi2 import fmi2CoSimulation, fmi2FMUstate, fmi2ModelExchange  # noqa: E402
from fmu_build_driver import OK, Slave, status_of  # noqa: E402

NAN, INF = float("nan"), float("inf")
EPOCH = 1.0e9  # an epoch start time in seconds (some masters count time from 1970)


def _real(slave: Slave, fn: str, vr: int, value: float = 0.0) -> int:
    f = getattr(slave.fmu, fn)
    vrs = (ctypes.c_uint * 1)(vr)
    vals = (ctypes.c_double * 1)(value)
    return status_of(f, slave.c, vrs, 1, vals)


def _initialized(d: Path, **params) -> Slave:
    s = Slave(d)
    s.init(**params)
    return s


def cases(ctrl: Path, plant: Path):
    """(name, FMU dir, function(slave) -> status, needs initialization)"""
    yield "get unknown Real vr", ctrl, lambda s: _real(s, "fmi2GetReal", 100000), True
    yield "set unknown Real vr", ctrl, lambda s: _real(s, "fmi2SetReal", 100000), True
    yield (
        "get unknown Integer vr",
        ctrl,
        lambda s: status_of(
            s.fmu.fmi2GetInteger, s.c, (ctypes.c_uint * 1)(999), 1, (ctypes.c_int * 1)()
        ),
        True,
    )
    yield (
        "set unknown Boolean vr",
        plant,
        lambda s: status_of(
            s.fmu.fmi2SetBoolean, s.c, (ctypes.c_uint * 1)(0), 1, (ctypes.c_int * 1)(1)
        ),
        True,
    )
    yield "set output tau", ctrl, lambda s: s.set_one("tau[1]", 1.0), True
    yield "set output q of plant", plant, lambda s: s.set_one("q[1]", 1.0), True
    yield "set fixed parameter after init", ctrl, lambda s: s.set_one("kp", 50.0), True
    yield "set NaN input", ctrl, lambda s: s.set_one("q[1]", NAN), True
    yield "set Inf input", plant, lambda s: s.set_one("tau[2]", INF), True
    yield "set -Inf parameter", ctrl, lambda s: s.set_one("alpha", -INF), False
    yield "n_substeps = 0", plant, lambda s: s.set_one("n_substeps", 0), False
    yield "lambda_kind = 7", ctrl, lambda s: s.set_one("lambda_kind", 7), False
    yield "doStep before initialization", ctrl, lambda s: s.step(0.0, 1e-3), False
    yield (
        "doStep in initialization mode",
        plant,
        lambda s: (s.fmu.enterInitializationMode(), s.step(0.0, 1e-3))[1],
        False,
    )
    yield "doStep h = 0", ctrl, lambda s: s.step(0.0, 0.0), True
    yield "doStep h < 0", plant, lambda s: s.step(0.0, -1e-3), True
    yield "doStep h = NaN", plant, lambda s: s.step(0.0, NAN), True
    yield "doStep at a wrong time", ctrl, lambda s: s.step(0.5, 1e-3), True
    yield "doStep after terminate", ctrl, lambda s: (s.fmu.terminate(), s.step(0.0, 1e-3))[1], True
    yield (
        "setReal after terminate",
        plant,
        lambda s: (s.fmu.terminate(), s.set_one("tau[1]", 1.0))[1],
        True,
    )
    yield (
        "terminate twice",
        plant,
        lambda s: (s.fmu.terminate(), status_of(s.fmu.fmi2Terminate, s.c))[1],
        True,
    )
    yield (
        "exitInitializationMode twice",
        ctrl,
        lambda s: status_of(s.fmu.fmi2ExitInitializationMode, s.c),
        True,
    )
    yield (
        "setupExperiment after init",
        ctrl,
        lambda s: status_of(s.fmu.fmi2SetupExperiment, s.c, 0, 0.0, 0.0, 0, 0.0),
        True,
    )
    yield (
        "directional derivative",
        ctrl,
        lambda s: status_of(s.fmu.fmi2GetDirectionalDerivative, s.c, None, 0, None, 0, None, None),
        True,
    )
    yield (
        "deserialize garbage",
        ctrl,
        lambda s: status_of(
            s.fmu.fmi2DeSerializeFMUstate,
            s.c,
            ctypes.create_string_buffer(b"x" * 64),
            64,
            ctypes.byref(fmi2FMUstate()),
        ),
        True,
    )
    yield (
        "set foreign FMU state",
        ctrl,
        lambda s: status_of(
            s.fmu.fmi2SetFMUstate,
            s.c,
            ctypes.cast(ctypes.create_string_buffer(256), ctypes.c_void_p),
        ),
        True,
    )
    yield (
        "non-finite controller step",
        ctrl,
        lambda s: (
            s.set_values({"dq[1]": 1e307, "dq[2]": -1e307, "dq_ref[1]": -1e307}),
            s.step(0.0, 1e-3),
        )[1],
        True,
    )
    yield (
        "non-finite plant step",
        plant,
        lambda s: (s.set_one("tau[1]", 1e300), s.step(0.0, 1e-3))[1],
        True,
    )
    # from an epoch start time (1e9 s) the time checks allow the master's rounding only
    yield (
        "doStep 0.5 s ahead from an epoch start",
        plant,
        lambda s: (s.init(start_time=EPOCH), s.step(EPOCH + 0.5, 1e-3))[1],
        False,
    )
    yield (
        "doStep past stopTime from an epoch start",
        ctrl,
        lambda s: (s.init(start_time=EPOCH, stop_time=EPOCH + 0.2), s.step(EPOCH, 0.5))[1],
        False,
    )


def instantiate_status(
    d: Path, guid: str | None, kind: int, name: bytes = b"bad"
) -> tuple[bool, str]:
    s = Slave(d)  # borrow its library and callbacks
    comp = s.fmu.fmi2Instantiate(
        name, kind, (guid or s.md.guid).encode(), b"", ctypes.byref(s._callbacks), 0, 0
    )
    logged = s.messages[-1][2] if s.messages else ""
    return comp is None, logged


#: instantiations that must fail: (case, GUID (None: the FMU's), fmuType, instance name)
INSTANTIATIONS = (
    (
        "instantiate with a wrong GUID",
        "{00000000-0000-0000-0000-000000000000}",
        fmi2CoSimulation,
        b"bad",
    ),
    ("instantiate for model exchange", None, fmi2ModelExchange, b"bad"),
    ("instantiate with a blank instance name", None, fmi2CoSimulation, b" \t"),
)


def main() -> None:
    ctrl, plant = Path(sys.argv[1]), Path(sys.argv[2])
    for name, d, call, init in cases(ctrl, plant):
        s = _initialized(d) if init else Slave(d)
        status = call(s)
        errors = [m for st, _, m in s.messages if st >= 2]
        # the instance still answers: getters are allowed in the error state
        out = (ctypes.c_double * 1)()
        alive = status_of(s.fmu.fmi2GetReal, s.c, (ctypes.c_uint * 1)(0), 1, out) == OK
        print(json.dumps({"case": name, "status": status, "logged": errors[-1:], "alive": alive}))
        sys.stdout.flush()
        s.free()
    for name, guid, kind, instance in INSTANTIATIONS:
        refused, logged = instantiate_status(ctrl, guid, kind, instance)
        print(json.dumps({"case": name, "status": 3 if refused else 0, "logged": [logged],
                          "alive": True}))  # fmt: skip
    print(json.dumps({"case": "done"}))


if __name__ == "__main__":
    main()
