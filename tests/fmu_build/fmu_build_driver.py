"""A thin driver over fmpy's FMU2Slave for the FMU tests: names instead of value references,
every status kept (fmpy raises on fmi2Discard/fmi2Error; we catch and return it), and the
log messages collected from the logger callback."""

from __future__ import annotations

import ctypes
import json
import subprocess
import sys
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

try:  # fmpy formats the logger's printf arguments with a native proxy
    from fmpy.logging import addLoggerProxy
except ImportError:  # pragma: no cover
    addLoggerProxy = None
from fmpy import calloc, free

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
_LOGGERS: list = []


def unzip(fmu: Path, into: Path) -> Path:
    into.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(into)
    return into


def status_of(call, *args) -> int:
    """The fmi2Status of a low-level fmpy call (which raises on discard and error)."""
    try:
        res = call(*args)
    except FMICallException as err:
        return err.status
    return OK if res is None else int(res)


class Slave:
    """One instance of an unzipped FMU, driven by variable names."""

    def __init__(self, unzipped: Path, instance_name: str = "test", logging_on: bool = False):
        self.md = read_model_description(str(unzipped))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=str(unzipped),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self._callbacks = self._make_callbacks()
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        self.c = self.fmu.component

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        def logger(env, name, status, category, message):
            self.messages.append((status, category.decode(), message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        if addLoggerProxy is not None:
            addLoggerProxy(ctypes.byref(cb))
        # fmpy's logger proxy keeps one process-wide target: the last one set. Keep every
        # logger alive for the process, so that an FMU logging later (e.g. one loaded by
        # vatc.cosim.fmus in the same test process) never calls a freed callback.
        _LOGGERS.append((logger, cb))
        return cb

    # -- by name ---------------------------------------------------------------------------
    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def type_of(self, name: str) -> str:
        t = self.vars[name].type
        return "Integer" if t == "Enumeration" else t

    def set_one(self, name: str, value) -> int:
        t = self.type_of(name)
        f = getattr(self.fmu, f"fmi2Set{t}")
        ctype = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}[t]
        return status_of(f, self.c, (ctypes.c_uint * 1)(self.vr(name)), 1, (ctype * 1)(value))

    def set_values(self, values: dict) -> None:
        for name, value in values.items():
            status = self.set_one(name, value)
            assert status == OK, (name, value, self.messages[-1:])

    def get(self, *names: str) -> list[float]:
        return [self.get_one(n) for n in names]

    def get_one(self, name: str):
        t = self.type_of(name)
        if t == "Real":
            return self.fmu.getReal([self.vr(name)])[0]
        if t == "Integer":
            return self.fmu.getInteger([self.vr(name)])[0]
        return self.fmu.getBoolean([self.vr(name)])[0]

    def get_array(self, block: str, n: int) -> list[float]:
        return self.fmu.getReal([self.vr(f"{block}[{i}]") for i in range(1, n + 1)])

    def set_array(self, block: str, values) -> None:
        vrs = [self.vr(f"{block}[{i}]") for i in range(1, len(values) + 1)]
        self.fmu.setReal(vrs, [float(x) for x in values])

    # -- life cycle ------------------------------------------------------------------------
    def init(self, start_time: float = 0.0, stop_time: float | None = None, **parameters) -> None:
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.set_values(parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, t: float, h: float) -> int:
        return status_of(self.fmu.fmi2DoStep, self.c, t, h, 1)

    def free(self) -> None:
        self.fmu.freeInstance()  # fmpy's freeInstance also unloads (dlclose) the library


def run_cases(script: Path, *dirs: Path) -> dict:
    """Run a misuse script (``script DIR...``) in a subprocess, so that a crash shows as a
    failure; {case name: its JSON row}. The script's last row is {"case": "done"}."""
    proc = subprocess.run([sys.executable, str(script), *map(str, dirs)], capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert rows and rows[-1]["case"] == "done", proc.stdout[-2000:] + proc.stderr[-2000:]
    return {r["case"]: r for r in rows[:-1]}
