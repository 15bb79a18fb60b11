"""Misuse of the FMI 3.0 units through fmpy's FMU3Slave calls, run in a subprocess (as
misuse_cases.py does for FMI 2.0): ``python fmi3_misuse_cases.py CONTROLLER_DIR PLANT_DIR``
prints one JSON object per line: {"case", "status", "logged", "alive"}; the misuses (refused),
a few valid uses beside them (accepted) and the instantiations that must fail."""

from __future__ import annotations

import ctypes
import json
import sys
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3FMUState

OK, DISCARD, ERROR = 0, 2, 3
NAN = float("nan")


class Slave3:
    """One FMI 3.0 instance with its log messages and every status kept."""

    def __init__(self, unzipped: Path, name: str = "misuse", logging_on: bool = False,
                 **instantiate) -> None:  # fmt: skip
        self.md = read_model_description(str(unzipped))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[str] = []
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=str(unzipped),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)  # fmt: skip

        def log(env, status, category, message):
            self.messages.append(message.decode())

        self.fmu.instantiate(logMessage=log, loggingOn=logging_on, **instantiate)
        self.c = self.fmu.component

    def init(self, start: float = 0.0, stop: float | None = None) -> None:
        self.fmu.enterInitializationMode(startTime=start, stopTime=stop)
        self.fmu.exitInitializationMode()

    def call(self, name: str, *args) -> int:
        try:
            res = getattr(self.fmu, name)(self.c, *args)
        except FMICallException as err:
            return err.status
        return OK if res is None else int(res)

    def set64(self, names: list[str], values: list[float], n: int | None = None) -> int:
        vrs = (ctypes.c_uint32 * len(names))(*[self.vr[x] for x in names])
        vals = (ctypes.c_double * len(values))(*values)
        return self.call("fmi3SetFloat64", vrs, len(names), vals, len(values) if n is None else n)

    def get64(self, names: list[str], n: int) -> int:
        vrs = (ctypes.c_uint32 * len(names))(*[self.vr[x] for x in names])
        vals = (ctypes.c_double * max(n, 1))()
        return self.call("fmi3GetFloat64", vrs, len(names), vals, n)

    def step(self, t: float, h: float) -> int:
        flags = [ctypes.c_bool() for _ in range(3)]
        last = ctypes.c_double()
        return self.call("fmi3DoStep", t, h, True, *map(ctypes.byref, flags), ctypes.byref(last))

    def alive(self) -> bool:
        vrs = (ctypes.c_uint32 * 1)(0)
        vals = (ctypes.c_double * 1)()
        return self.call("fmi3GetFloat64", vrs, 1, vals, 1) in (OK, ERROR)


#: an epoch start time in seconds (some masters count time from 1970)
EPOCH = 1.0e9
#: cases run with loggingOn = true: a discard is logged only then (FMI 3.0, fmi3Discard)
LOGGING_ON = {"controller step of 1e300 s", "non-finite plant step"}


def _epoch(s: Slave3, stop: float | None = None) -> None:
    s.init(start=EPOCH, stop=stop)


def _epoch_steps(s: Slave3, steps: int = 200, h: float = 1e-3) -> int:
    """The valid use: t_k = t_0 + k h, as a master computes its time points."""
    _epoch(s, stop=EPOCH + steps * h)
    for k in range(steps):
        status = s.step(EPOCH + k * h, h)
        if status != OK:
            return status
    return OK


def _retry_after_discard(s: Slave3) -> int:
    """A discarded step leaves the FMU in Step Mode at t = 0: a smaller step may follow."""
    assert s.step(0.0, 1e300) == DISCARD
    return s.step(0.0, 1e-3)


def _start_value_in_instantiated(s: Slave3) -> int:
    """FMI 3.0 getters are allowed from Instantiated on (random call sequences found them
    refused): the start value of kp, before initialization."""
    vals = (ctypes.c_double * 1)()
    status = s.call("fmi3GetFloat64", (ctypes.c_uint32 * 1)(s.vr["kp"]), 1, vals, 1)
    return status if vals[0] == 100.0 else ERROR


def _state(s: Slave3) -> fmi3FMUState:
    state = fmi3FMUState()
    s.fmu.fmi3GetFMUState(s.c, ctypes.byref(state))
    return state


def cases(ctrl: Path, plant: Path):
    """(name, FMU dir, function(slave, other) -> status, initialized)"""
    yield (
        "get unknown vr",
        ctrl,
        lambda s, o: s.call(
            "fmi3GetFloat64", (ctypes.c_uint32 * 1)(100000), 1, (ctypes.c_double * 1)(), 1
        ),
        True,
    )
    yield "nValues mismatch", ctrl, lambda s, o: s.set64(["q"], [0.1, 0.2], n=1), True
    yield (
        "Float64 call on a Boolean",
        ctrl,
        lambda s, o: s.call(
            "fmi3GetFloat64",
            (ctypes.c_uint32 * 1)(s.vr["builtin_reference"]),
            1,
            (ctypes.c_double * 1)(),
            1,
        ),
        True,
    )
    yield "set output tau", ctrl, lambda s, o: s.set64(["tau"], [1.0, 2.0]), True
    yield "set fixed parameter after init", ctrl, lambda s, o: s.set64(["kp"], [50.0]), True
    yield "set time", plant, lambda s, o: s.set64(["time"], [1.0]), True
    yield "set NaN input", ctrl, lambda s, o: s.set64(["q"], [NAN, 0.0]), True
    yield "negative mass", plant, lambda s, o: s.set64(["m2"], [-10.0]), False
    yield "doStep before initialization", plant, lambda s, o: s.step(0.0, 1e-3), False
    yield "doStep at a wrong time", plant, lambda s, o: s.step(5.0, 1e-3), True
    yield "doStep with a negative step", ctrl, lambda s, o: s.step(0.0, -1e-3), True
    yield "controller step of 1e300 s", ctrl, lambda s, o: s.step(0.0, 1e300), True
    yield (
        "non-finite plant step",
        plant,
        lambda s, o: (s.set64(["tau"], [1e300, 0.0]), s.step(0.0, 1e-3))[1],
        True,
    )
    yield "event mode", ctrl, lambda s, o: s.call("fmi3EnterEventMode"), True
    yield "state of the other FMU", plant, lambda s, o: s.call("fmi3SetFMUState", _state(o)), True
    yield "corrupted serialized state", ctrl, _corrupted, True
    yield (
        "doStep 0.5 s ahead from an epoch start",
        plant,
        lambda s, o: (_epoch(s), s.step(EPOCH + 0.5, 1e-3))[1],
        False,
    )
    yield (
        "doStep past stopTime from an epoch start",
        ctrl,
        lambda s, o: (_epoch(s, stop=EPOCH + 0.2), s.step(EPOCH, 0.5))[1],
        False,
    )
    yield "discard with logging off", ctrl, lambda s, o: s.step(0.0, 1e300), True


def accepted_cases(ctrl: Path, plant: Path):
    """Valid uses next to the misuses: (name, FMU dir, function(slave) -> status, initialized)."""
    yield "epoch start time, 200 steps", plant, _epoch_steps, False
    yield "retry after a discarded step", ctrl, _retry_after_discard, True
    yield "get a start value in Instantiated", ctrl, _start_value_in_instantiated, False


def _corrupted(s: Slave3, other: Slave3) -> int:
    state = _state(s)
    size = ctypes.c_size_t()
    s.fmu.fmi3SerializedFMUStateSize(s.c, state, ctypes.byref(size))
    buf = (ctypes.c_uint8 * size.value)()
    s.fmu.fmi3SerializeFMUState(s.c, state, buf, size.value)
    buf[size.value - 12] ^= 0x04
    out = fmi3FMUState()
    return s.call("fmi3DeserializeFMUState", buf, size.value, ctypes.byref(out))


def main() -> None:
    ctrl, plant = Path(sys.argv[1]), Path(sys.argv[2])
    for name, d, fn, initialized in cases(ctrl, plant):
        other = Slave3(plant if d == ctrl else ctrl, "other")
        other.init()
        s = Slave3(d, logging_on=name in LOGGING_ON)
        if initialized:
            s.init()
        status = fn(s, other)
        print(json.dumps({"case": name, "status": status, "logged": s.messages[-1:],
                          "alive": s.alive()}), flush=True)  # fmt: skip
    for name, d, fn, initialized in accepted_cases(ctrl, plant):
        s = Slave3(d)
        if initialized:
            s.init()
        status = fn(s)
        print(json.dumps({"case": name, "status": status, "logged": s.messages[-1:],
                          "alive": s.alive()}), flush=True)  # fmt: skip
    for name, token, instance, options in INSTANTIATIONS:
        md = read_model_description(str(ctrl))
        fmu = FMU3Slave(guid=token or md.guid, unzipDirectory=str(ctrl),
                        modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=instance)  # fmt: skip
        logged: list[str] = []

        def log(env, status, category, message, logged=logged):
            logged.append(message.decode())

        try:
            fmu.instantiate(logMessage=log, **options)
            status = OK
        except Exception:
            status = ERROR
        print(json.dumps({"case": name, "status": status, "logged": logged[-1:],
                          "alive": True}))  # fmt: skip
    print(json.dumps({"case": "done"}))


#: instantiations that must fail: (case, instantiation token (None: the FMU's), instance
#: name, keywords of fmpy's instantiate)
INSTANTIATIONS = (
    ("instantiate with a wrong token", "{wrong}", "x", {}),
    ("instantiate with eventModeUsed", None, "x", {"eventModeUsed": True}),
    ("instantiate with a blank instance name", None, " \t", {}),
)


if __name__ == "__main__":
    main()
