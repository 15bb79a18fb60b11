"""Random FMI 3.0 and 2.0 co-simulation call sequences against a model of the standard's state
machine (issue 21).

``python call_sequences.py FMU_DIR [--seeds A:B] [--calls N]`` runs the seeded sequences on one
unzipped FMU (its fmiVersion says which model) through ctypes, in this process. Before each call
it prints ``{"seed", "call"}``, so that a crash's last lines name the seed and the call; a
sequence whose status, log or values differ from the model's prediction prints ``{"seed",
"failure", "sequence"}`` (the calls so far, each with what was predicted and got); the last line
is ``{"summary": ...}``. ``--seeds 17:18`` replays sequence 17 alone.

The model, from the standard's text (FMI 3.0.x 2.3 / 4.2, FMI 2.0.4 4.2.4), restricted to what
these FMUs declare (co-simulation only, canGetAndSetFMUState, canSerializeFMUState; no
hasEventMode, no directional derivatives, maxOutputDerivativeOrder = 0, no clocks, no
structural parameters, no tunable parameters):

* a call not allowed in the state, or with illegal arguments, is refused: fmi*Error with an
  Error message through the logger (if one was given), and nothing changes but the state:
  FMI 3.0 enters Terminated ("If any function called in super state FMU State Settable returns
  fmi3Error, the FMU enters state Terminated"), FMI 2.0 its error state. From there the FMU
  answers getters (for diagnosis), the FMU-state functions (a state saved before may be
  restored), fmi*Reset and fmi*FreeInstance;
* fmi3Discard leaves the FMU "in the same state as before the call": Step Mode at the step's
  start, so a smaller step may follow; fmi2Discard from fmi2DoStep enters stepFailed, where only
  getters, the status functions, the FMU-state functions, terminate, reset and free are allowed;
* FMI 3.0 logging: with loggingOn = false only Error messages reach the logger; with
  loggingOn = true a Discard is logged;
* an FMU state carries the state machine's state, the time, stopTime and every value: setting
  it restores all of them; fmi*FreeInstance frees the states the importer did not free (FMI 2.0:
  every block allocated through allocateMemory is freed by the time fmi2FreeInstance returns).

What the FMU is allowed not to detect (an importer's obligation the standard does not ask the
FMU to check) is accepted: FMI 3.0 getters after setters in Step Mode without fmi3DoStep in
between, fmi2EnterInitializationMode without fmi2SetupExperiment; SetDebugLogging's categories
are not exercised (the FMU has one log level).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import random
import sys
from ctypes import c_bool, c_char_p, c_double, c_int, c_size_t, c_uint32, c_void_p
from dataclasses import dataclass, field, replace
from pathlib import Path

from fmpy import read_model_description

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
NAN, INF = float("nan"), float("inf")
EPS = sys.float_info.epsilon
EPOCH = 1.0e9  # an epoch start time in seconds (some masters count time from 1970)

# the states of the model (FMI 3.0: Terminated after an error as after fmi3Terminate)
START, INSTANTIATED, INIT, STEP, FAILED, TERMINATED, ERROR_STATE = (
    "start", "instantiated", "initializationMode", "step", "stepFailed", "terminated", "error",
)  # fmt: skip
LIVE = (INSTANTIATED, INIT, STEP, FAILED, TERMINATED, ERROR_STATE)


def same_instant(t: float, fmu_time: float, h: float) -> bool:
    """The FMU's contract for the master's time points (docs/fmu.md): a few ulps of t + h and
    1e-12 h; the generator's times are either within 2 ulps or at least 1e-3 s away."""
    return math.isfinite(t) and abs(t - fmu_time) <= 4 * EPS * (abs(t) + abs(h)) + 1e-12 * abs(h)


# ---- the variables of modelDescription.xml -------------------------------------------------
@dataclass(frozen=True)
class Var:
    name: str
    vr: int
    kind: str  # FMI 3.0: Float64, Int32, Int64 (enumerations), Boolean; FMI 2.0: Real, ...
    causality: str
    size: int  # FMI 3.0 array elements
    start: tuple
    lo: float
    hi: float

    @property
    def settable_kind(self) -> bool:
        return self.causality in ("input", "parameter")


def _parse(kind: str, text: str | None, size: int) -> tuple:
    if text is None:
        return (0,) * size
    words = text.split()
    if kind == "Boolean":
        return tuple(w in ("true", "1") for w in words)
    if kind in ("Float64", "Real"):
        return tuple(float(w) for w in words)
    return tuple(int(w) for w in words)


def read_variables(fmu_dir: Path) -> tuple[int, list[Var], object]:
    md = read_model_description(str(fmu_dir))
    version = int(md.fmiVersion[0])
    out = []
    for v in md.modelVariables:
        kind = v.type
        if kind == "Enumeration":
            kind = "Int64" if version == 3 else "Integer"
        size = math.prod(int(d.start) for d in v.dimensions) if v.dimensions else 1
        out.append(Var(v.name, v.valueReference, kind, v.causality, size,
                       _parse(kind, v.start, size),
                       float(v.min) if v.min is not None else -INF,
                       float(v.max) if v.max is not None else INF))  # fmt: skip
    return version, out, md


# ---- the model's view of one instance ------------------------------------------------------
@dataclass
class Snapshot:
    """What an FMU state holds: the state machine's state, time, stopTime and every value."""

    mode: str
    time: float = 0.0
    stop: float | None = None
    values: dict = field(default_factory=dict)  # (kind, vr) -> tuple, inputs and parameters


@dataclass
class Handle:
    """An FMU state the importer holds (the FMU's pointer lives in the executor)."""

    snap: Snapshot | None  # None: freed (the importer's variable is NULL again)


@dataclass
class Expect:
    statuses: tuple  # the statuses the model allows
    why: str  # why refused ("" if allowed)


class Model:
    """The standard's co-simulation state machine for one FMU and one instance at a time."""

    def __init__(self, version: int, variables: list[Var], md) -> None:
        self.version = version
        self.vars = [v for v in variables if v.causality != "independent"]
        self.time_var = next((v for v in variables if v.causality == "independent"), None)
        self.cs = md.coSimulation
        self.guid = md.guid
        self.start_values = {(v.kind, v.vr): v.start for v in self.vars if v.settable_kind}
        self.by_name = {v.name: v for v in self.vars}
        self.n_max = int(self.by_name["n_substeps"].hi)
        self.now = Snapshot(START)
        self.logging_on = False
        self.has_logger = True
        self.handles: list[Handle] = []
        self.blobs: list[Snapshot] = []  # serialized states (bytes in the executor)
        self.serialized_size: int | None = None

    # -- states ------------------------------------------------------------------------------
    def fresh(self) -> Snapshot:
        return Snapshot(INSTANTIATED, values=dict(self.start_values))

    def refuse(self) -> None:
        self.now.mode = TERMINATED if self.version == 3 else ERROR_STATE

    def getter_states(self) -> tuple:
        if self.version == 3:  # "Instantiated: returns the current start values"
            return (INSTANTIATED, INIT, STEP, TERMINATED)
        return (INIT, STEP, FAILED, TERMINATED, ERROR_STATE)

    def setter_states(self, var: Var) -> tuple:
        if var.causality == "input":
            return (INSTANTIATED, INIT, STEP)
        if var.causality == "parameter":  # all fixed: before initialization ends
            return (INSTANTIATED, INIT)
        return ()

    def value_ok(self, var: Var, x) -> bool:
        if var.kind == "Boolean":
            return True
        return bool(math.isfinite(x) and var.lo <= x <= var.hi)

    def free_all(self) -> None:
        for h in self.handles:
            h.snap = None
        self.blobs.clear()


# ---- values the generator uses -------------------------------------------------------------
def valid_value(rng: random.Random, var: Var, k: int):
    """A value that keeps the model's outputs finite and the steps cheap."""
    if var.kind == "Boolean":
        return rng.random() < 0.5
    if var.kind not in ("Float64", "Real"):
        if var.name == "n_substeps":
            return rng.choice((1, 2, 3))
        lo = int(var.lo) if math.isfinite(var.lo) else 0
        hi = int(var.hi) if math.isfinite(var.hi) else lo + 3
        return rng.randint(lo, min(hi, lo + 3))
    if var.causality == "input":
        return rng.uniform(-1.0, 1.0) * (5.0 if var.name.startswith("tau") else 1.0)
    base = var.start[k % len(var.start)]
    return min(max(base * rng.uniform(0.8, 1.25), var.lo), var.hi)


def invalid_value(rng: random.Random, var: Var):
    """A value the FMU must refuse, or None if the variable's type has none."""
    if var.kind == "Boolean":
        return None
    if var.kind in ("Float64", "Real"):
        options = [NAN, INF, -INF]
        options += [var.lo - 1.0] if math.isfinite(var.lo) else []
        options += [var.hi + 1.0] if math.isfinite(var.hi) else []
        return rng.choice(options)
    if math.isfinite(var.lo):
        return int(var.lo) - 1
    return None


# ---- the generator and the model's prediction -----------------------------------------------
class Sequence:
    """One seeded sequence: generate a call from the model's state, predict, run, compare."""

    def __init__(self, model: Model, executor, seed: int) -> None:
        self.m = model
        self.x = executor
        self.rng = random.Random(seed)
        self.seed = seed
        self.log: list[dict] = []

    # -- generation --------------------------------------------------------------------------
    def next_call(self) -> dict:
        r, m = self.rng, self.m
        mode = m.now.mode
        if mode == START:
            if r.random() < 0.2:
                return self.bad_instantiate()
            name = r.choice(["fuzz", "a b", "x1"])
            return {"fn": "Instantiate", "logging_on": r.random() < 0.4,
                    "logger": r.random() < 0.95, "name": name}  # fmt: skip
        if r.random() < 0.55:  # a call the state machine allows, to move on
            return self.progress_call()
        return r.choice(self.misuse_makers())()

    def progress_call(self) -> dict:
        r, mode = self.rng, self.m.now.mode
        options = {
            INSTANTIATED: ["enter", "enter", "set", "get", "state"],
            INIT: ["exit", "exit", "set", "get", "state"],
            STEP: ["step", "step", "step", "set", "get", "state", "terminate"],
            FAILED: ["get", "state", "status", "terminate", "reset"],
            TERMINATED: ["get", "state", "reset", "free"],
            ERROR_STATE: ["get", "state", "reset", "free"],
        }[mode]
        if self.m.version == 2 and mode == INSTANTIATED:
            options.append("setup")
        if self.m.version == 2 and mode in (STEP, TERMINATED):
            options.append("status")
        pick = r.choice(options)
        if pick == "enter":
            return self.enter_call(valid=True)
        if pick == "setup":
            return self.setup_call(valid=True)
        if pick == "exit":
            return {"fn": "ExitInit"}
        if pick == "terminate":
            return {"fn": "Terminate"}
        if pick == "reset":
            return {"fn": "Reset"}
        if pick == "free":
            return {"fn": "FreeInstance"}
        if pick == "step":
            return self.step_call(valid=True)
        if pick == "set":
            return self.set_call(valid=True)
        if pick == "get":
            return self.get_call(valid=True)
        if pick == "status":
            return self.status_call()
        return self.state_call(valid=True)

    def misuse_makers(self) -> list:
        r = self.rng
        makers = [
            lambda: self.enter_call(valid=False),
            lambda: {"fn": "ExitInit"},
            lambda: {"fn": "Terminate"},
            lambda: {"fn": "Reset"},
            lambda: self.step_call(valid=False),
            lambda: self.step_call(valid=False),
            lambda: self.step_call(valid=True),
            lambda: self.set_call(valid=False),
            lambda: self.set_call(valid=True),
            lambda: self.get_call(valid=False),
            lambda: self.state_call(valid=False),
            lambda: self.state_call(valid=True),
            lambda: {"fn": "SetDebugLogging", "on": r.random() < 0.5, "null_categories": False},
            lambda: {"fn": "SetDebugLogging", "on": r.random() < 0.5, "null_categories": True},
            lambda: {"fn": "NotProvided", "which": r.randrange(len(self.x.NOT_PROVIDED))},
            lambda: {"fn": "NullInstance", "which": r.randrange(len(self.x.NULL_CALLS))},
            self.bad_instantiate,
            lambda: {"fn": "FreeInstance"},
        ]
        if self.m.version == 2:
            makers += [lambda: self.setup_call(valid=False), self.status_call]
        return makers

    def bad_instantiate(self) -> dict:
        kinds = ["token", "blank", "empty", "null_name", "model_exchange"]
        if self.m.version == 3:
            kinds += ["event_mode", "event_mode", "intermediate"]
        else:
            kinds += ["no_allocator"]
        return {"fn": "BadInstantiate", "kind": self.rng.choice(kinds)}

    def start_time(self) -> float:
        return self.rng.choice([0.0, 0.0, EPOCH, 1.5, -2.0])

    def experiment(self, valid: bool) -> dict:
        r = self.rng
        t0 = self.start_time()
        stop = r.choice([None, None, t0 + 0.05, t0 + 0.2, t0 + 2.0])
        if not valid:
            t0, stop = r.choice([(NAN, None), (INF, None), (t0, t0 - 1.0), (t0, NAN)])
        return {"start": t0, "stop": stop}

    def enter_call(self, valid: bool) -> dict:
        if self.m.version == 2:
            return {"fn": "EnterInit"}
        return {"fn": "EnterInit", **self.experiment(valid)}

    def setup_call(self, valid: bool) -> dict:
        return {"fn": "Setup", **self.experiment(valid)}

    def step_call(self, valid: bool) -> dict:
        r, now = self.rng, self.m.now
        t = now.time
        if r.random() < 0.3:  # as a master that computes t_k = t_0 + k H: an ulp or two off
            t = math.nextafter(t, r.choice([INF, -INF]))
        hs = [1e-3, 1e-3, 1e-2, 0.1, 0.5]
        if now.stop is not None and now.stop > t:
            hs.append(now.stop - t)  # land on stopTime
        if now.stop is None:
            hs += [1e300, 1e300]  # more RK4 steps than n_substeps allows: discarded
        h = r.choice(hs)
        call = {"fn": "DoStep", "t": t, "h": h, "null_out": False}
        if valid:
            return call
        kind = r.choice(["t", "t", "h", "stop", "null" if self.m.version == 3 else "t"])
        if kind == "t":
            call["t"] = now.time + r.choice([0.5, -0.5, 1e-3, -1e-3, h, NAN])
        elif kind == "h":
            call["h"] = r.choice([0.0, -1e-3, NAN, INF, -INF])
        elif kind == "stop":
            call["h"] = (now.stop - t + r.choice([0.5, 1e-3])) if now.stop is not None else 1e6
        else:
            call["null_out"] = True
        return call

    def pick_vars(self, settable: bool) -> list[Var]:
        pool = [v for v in self.m.vars if v.settable_kind] if settable else list(self.m.vars)
        return self.rng.sample(pool, k=min(len(pool), self.rng.choice([1, 1, 2, 3])))

    def group(self, settable: bool, kind: str | None = None) -> list[Var]:
        """A few variables of one type (a call takes one type)."""
        first = self.pick_vars(settable)[0] if kind is None else None
        kind = kind or first.kind
        pool = [v for v in self.m.vars if v.kind == kind and (v.settable_kind or not settable)]
        return self.rng.sample(pool, k=min(len(pool), self.rng.choice([1, 1, 2, 3])))

    def set_call(self, valid: bool) -> dict:
        r = self.rng
        mode = self.m.now.mode
        if valid:  # variables this state lets be set
            pool = [v for v in self.m.vars if mode in self.m.setter_states(v)]
            if not pool:
                return self.get_call(valid=True)
            kind = r.choice(pool).kind
            vs = [v for v in pool if v.kind == kind]
            vs = r.sample(vs, k=min(len(vs), r.choice([1, 1, 2, 3])))
        else:
            vs = self.group(settable=r.random() < 0.7)
        refs = [v.vr for v in vs]
        values = [valid_value(r, v, k) for v in vs for k in range(v.size)]
        n_values = len(values)
        kind = vs[0].kind
        if not valid:
            bad = r.choice(["value", "n" if self.m.version == 3 else "value", "vr", "wrong_type",
                            "null", "time"])  # fmt: skip
            if bad == "value":
                k = r.randrange(len(values))
                owner = [v for v in vs for _ in range(v.size)][k]
                x = invalid_value(r, owner)
                if x is None:
                    bad = "vr"
                else:
                    values[k] = x
            if bad == "n":
                n_values += r.choice([-1, 1]) if n_values > 1 else 1
            elif bad == "vr":
                refs[r.randrange(len(refs))] = 100000
            elif bad == "wrong_type":
                kind = r.choice([k for k in self.kinds() if k != kind])
                values = [0] * n_values
            elif bad == "time" and self.m.version == 3:
                kind, refs, values, n_values = "Float64", [self.m.time_var.vr], [1.0], 1
            elif bad in ("null", "time"):
                return {"fn": "Set", "kind": kind, "refs": refs, "values": values,
                        "n": n_values, "null": True}  # fmt: skip
        return {"fn": "Set", "kind": kind, "refs": refs, "values": values, "n": n_values,
                "null": False}  # fmt: skip

    def kinds(self) -> list[str]:
        return sorted({v.kind for v in self.m.vars})

    def get_call(self, valid: bool) -> dict:
        r = self.rng
        vs = self.group(settable=False)
        refs = [v.vr for v in vs]
        kind = vs[0].kind
        if self.m.version == 3 and kind == "Float64" and r.random() < 0.2:
            refs.append(self.m.time_var.vr)
        n = sum(self.m_size(kind, x) for x in refs)
        call = {"fn": "Get", "kind": kind, "refs": refs, "n": n, "null": False}
        if not valid:
            bad = r.choice(["n" if self.m.version == 3 else "vr", "vr", "wrong_type", "null"])
            if bad == "n":
                call["n"] = n + r.choice([-1, 1])
            elif bad == "vr":
                call["refs"] = refs[:-1] + [100000]
            elif bad == "wrong_type":
                call["kind"] = r.choice([k for k in self.kinds() if k != kind])
            else:
                call["null"] = True
        return call

    def m_size(self, kind: str, vr: int) -> int:
        if self.m.time_var is not None and kind == "Float64" and vr == self.m.time_var.vr:
            return 1
        return next(v.size for v in self.m.vars if v.kind == kind and v.vr == vr)

    def state_call(self, valid: bool) -> dict:
        r, m = self.rng, self.m
        live = [i for i, h in enumerate(m.handles) if h.snap is not None]
        nulls = [i for i, h in enumerate(m.handles) if h.snap is None]
        choices = ["get_new", "get_new"]
        if live:
            choices += ["get_into", "set", "set", "free", "size"]
            if m.serialized_size is not None:
                choices += ["serialize"]
        if m.blobs:
            choices += ["deserialize", "deserialize"]
        if nulls:
            choices += ["free_null"]
        if not valid:
            choices = ["get_null", "get_garbage", "set_garbage", "set_null", "free_nullptr",
                       "size_null", "deserialize_bad"]  # fmt: skip
            if live and m.serialized_size is not None:
                choices += ["serialize_small", "serialize_null"]
        op = r.choice(choices)
        handle = r.choice(live) if live else None
        if op == "free_null":
            handle = r.choice(nulls)
        call = {"fn": "State", "op": op, "handle": handle}
        if op == "deserialize":
            call["blob"] = r.randrange(len(m.blobs))
        if op == "deserialize_bad":
            call["blob"] = r.randrange(len(m.blobs)) if m.blobs else None
            call["bad"] = r.choice(["flip", "short", "garbage", "null"])
        return call

    def status_call(self) -> dict:
        r = self.rng
        return {"fn": "Status", "which": r.choice(["real_time", "bool_terminated", "status",
                                                     "integer", "null"])}  # fmt: skip

    # -- prediction --------------------------------------------------------------------------
    def predict(self, call: dict) -> Expect:  # noqa: C901 (one table of the standard's rules)
        m, fn = self.m, call["fn"]
        mode = m.now.mode
        v3 = m.version == 3
        if fn == "Instantiate":
            return Expect((OK,), "")
        if fn == "NullInstance":  # fmi*FreeInstance(NULL) is ignored; the others refuse
            return Expect((OK,), "") if call["which"] == 0 else Expect((ERROR,), "NULL instance")
        if fn == "BadInstantiate":
            return Expect((ERROR,), f"instantiate: {call['kind']}")
        if fn == "FreeInstance":
            return Expect((OK,), "")
        if fn == "SetDebugLogging":
            return Expect((ERROR,), "NULL categories") if call["null_categories"] else Expect(
                (OK,), "")  # fmt: skip
        if fn == "NotProvided":
            return Expect((ERROR,), "not declared in modelDescription.xml")
        if fn == "Setup":
            if mode != INSTANTIATED:
                return Expect((ERROR,), f"fmi2SetupExperiment in {mode}")
            return self.experiment_expect(call)
        if fn == "EnterInit":
            if mode != INSTANTIATED:
                return Expect((ERROR,), f"EnterInitializationMode in {mode}")
            return self.experiment_expect(call) if v3 else Expect((OK,), "")
        if fn == "ExitInit":
            return Expect((OK,), "") if mode == INIT else Expect((ERROR,), f"Exit in {mode}")
        if fn == "Terminate":
            if mode in (STEP, FAILED):
                return Expect((OK,), "")
            return Expect((ERROR,), f"Terminate in {mode}")
        if fn == "Reset":
            return Expect((OK,), "")
        if fn == "DoStep":
            return self.step_expect(call)
        if fn == "Set":
            return self.values_expect(call, setting=True)
        if fn == "Get":
            return self.values_expect(call, setting=False)
        if fn == "State":
            return self.state_expect(call)
        if fn == "Status":
            if mode not in (STEP, FAILED, TERMINATED):
                return Expect((ERROR,), f"status in {mode}")
            if call["which"] == "null":
                return Expect((ERROR,), "NULL value")
            if call["which"] in ("real_time", "bool_terminated"):
                return Expect((OK,), "")
            return Expect((DISCARD,), "")  # a status kind this FMU does not provide
        raise ValueError(fn)

    def experiment_expect(self, call: dict) -> Expect:
        t0, stop = call["start"], call["stop"]
        if not math.isfinite(t0):
            return Expect((ERROR,), "startTime not finite")
        if stop is not None and not stop >= t0:
            return Expect((ERROR,), "stopTime before startTime")
        return Expect((OK,), "")

    def step_expect(self, call: dict) -> Expect:
        now = self.m.now
        t, h = call["t"], call["h"]
        if now.mode != STEP:
            return Expect((ERROR,), f"DoStep in {now.mode}")
        if call["null_out"]:
            return Expect((ERROR,), "NULL output argument")
        if not (h > 0 and math.isfinite(h)):
            return Expect((ERROR,), "step size")
        if not same_instant(t, now.time, h):
            return Expect((ERROR,), "time off the FMU's time")
        if now.stop is not None and t + h > now.stop + 4 * EPS * (abs(t) + h) + 1e-12 * h:
            return Expect((ERROR,), "past stopTime")
        max_step = now.values[(self.m.by_name["max_step"].kind, self.m.by_name["max_step"].vr)]
        if h / max_step[0] > 2 * self.m.n_max:
            return Expect((DISCARD,), "")
        return Expect((OK,), "")

    def resolve(self, kind: str, refs: list[int]) -> list[Var] | None:
        out = []
        for r in refs:
            v = next((x for x in self.m.vars if x.kind == kind and x.vr == r), None)
            if v is None:
                time_var = self.m.time_var
                if time_var is not None and kind == "Float64" and r == time_var.vr:
                    out.append(time_var)
                    continue
                return None
            out.append(v)
        return out

    def values_expect(self, call: dict, setting: bool) -> Expect:
        m, mode = self.m, self.m.now.mode
        if setting and mode not in (INSTANTIATED, INIT, STEP):
            return Expect((ERROR,), f"Set in {mode}")
        if not setting and mode not in m.getter_states():
            return Expect((ERROR,), f"Get in {mode}")
        if call["null"] and call["refs"]:
            return Expect((ERROR,), "NULL array")
        vs = self.resolve(call["kind"], call["refs"])
        if vs is None:
            return Expect((ERROR,), "unknown value reference for the type")
        if sum(v.size for v in vs) != call["n"]:
            return Expect((ERROR,), "nValues")
        if setting:
            k = 0
            for v in vs:
                if mode not in m.setter_states(v):
                    return Expect((ERROR,), f"{v.name} ({v.causality}) cannot be set in {mode}")
                for _ in range(v.size):
                    if not m.value_ok(v, call["values"][k]):
                        return Expect((ERROR,), f"{v.name} = {call['values'][k]}")
                    k += 1
        return Expect((OK,), "")

    def state_expect(self, call: dict) -> Expect:
        op = call["op"]
        if op in ("get_null", "get_garbage", "set_garbage", "set_null", "free_nullptr",
                  "size_null", "deserialize_bad", "serialize_small", "serialize_null"):  # fmt: skip
            return Expect((ERROR,), op)
        return Expect((OK,), "")

    # -- the model's transitions after the FMU answered as allowed ----------------------------
    def apply(self, call: dict, status: int, out: dict) -> str | None:
        """Move the model; None, or what the FMU's answer contradicts."""
        m, fn = self.m, call["fn"]
        now = m.now
        if status == ERROR:
            if fn in ("BadInstantiate", "NullInstance"):
                return None
            m.refuse()
            return None
        if fn == "Instantiate":
            m.now = m.fresh()
            m.logging_on = call["logging_on"]
            m.has_logger = call["logger"]
        elif fn == "FreeInstance":
            m.now = Snapshot(START)
            m.free_all()
            m.handles.clear()
            m.serialized_size = None
        elif fn == "SetDebugLogging":
            m.logging_on = call["on"]
        elif fn in ("Setup", "EnterInit"):
            if "start" in call:
                now.time, now.stop = call["start"], call["stop"]
            if fn == "EnterInit":
                now.mode = INIT
        elif fn == "ExitInit":
            now.mode = STEP
        elif fn == "Terminate":
            now.mode = TERMINATED
        elif fn == "Reset":
            m.now = m.fresh()
        elif fn == "DoStep":
            if status == OK:
                now.time = call["t"] + call["h"]
            elif m.version == 2:
                now.mode = FAILED
            if m.version == 3 and out["last"] != now.time:
                return f"lastSuccessfulTime {out['last']!r}, the model says {now.time!r}"
            if m.version == 3 and any(out["flags"]):
                return f"eventHandlingNeeded/terminateSimulation/earlyReturn = {out['flags']}"
        elif fn == "Set":
            vs = self.resolve(call["kind"], call["refs"])
            k = 0
            for v in vs:
                now.values[(v.kind, v.vr)] = tuple(call["values"][k : k + v.size])
                k += v.size
        elif fn == "Get":
            return self.check_values(call, out["values"])
        elif fn == "State":
            return self.apply_state(call, out)
        elif fn == "Status":
            if call["which"] == "real_time" and out["value"] != now.time:
                return f"lastSuccessfulTime {out['value']!r}, the model says {now.time!r}"
            if call["which"] == "bool_terminated" and out["value"]:
                return "fmi2Terminated status is true"
        return None

    def check_values(self, call: dict, got: list) -> str | None:
        k = 0
        for v in self.resolve(call["kind"], call["refs"]):
            values = got[k : k + v.size]
            k += v.size
            if v.causality == "independent":
                expected = (self.m.now.time,)
            elif v.settable_kind:
                expected = self.m.now.values[(v.kind, v.vr)]
            else:  # an output: finite
                if not all(math.isfinite(x) for x in values):
                    return f"{v.name} = {values}"
                continue
            if v.kind == "Boolean":
                values = [bool(x) for x in values]
            if tuple(values) != tuple(expected):
                return f"{v.name} = {values}, the model says {list(expected)}"
        return None

    def apply_state(self, call: dict, out: dict) -> str | None:
        m, op = self.m, call["op"]
        snap = replace(m.now, values=dict(m.now.values))
        if op == "get_new":
            m.handles.append(Handle(snap))
        elif op == "get_into":
            m.handles[call["handle"]].snap = snap
            if out.get("moved"):
                return "fmi*GetFMUState into an existing state returned another pointer"
        elif op == "set":
            saved = m.handles[call["handle"]].snap
            m.now = replace(saved, values=dict(saved.values))
        elif op in ("free", "free_null"):
            m.handles[call["handle"]].snap = None
        elif op == "size":
            if m.serialized_size not in (None, out["size"]):
                return f"serialized size {out['size']} after {m.serialized_size}"
            m.serialized_size = out["size"]
        elif op == "serialize":
            m.blobs.append(replace(m.handles[call["handle"]].snap))
        elif op == "deserialize":
            m.handles.append(Handle(replace(m.blobs[call["blob"]])))
        return None

    # -- one call ----------------------------------------------------------------------------
    def run(self, n_calls: int) -> str | None:
        """Run n_calls calls and free the instance; None, or the failure."""
        for k in range(n_calls + 1):
            call = self.next_call() if k < n_calls else {"fn": "FreeInstance"}
            if call["fn"] == "FreeInstance" and self.m.now.mode == START:
                if k == n_calls:
                    break
                call = {"fn": "NullInstance", "which": 0}
            print(json.dumps({"seed": self.seed, "call": call}), flush=True)
            expect = self.predict(call)
            logging_on, has_logger, mode = self.m.logging_on, self.m.has_logger, self.m.now.mode
            if call["fn"] == "Instantiate":
                logging_on, has_logger = call["logging_on"], call["logger"]
            status, out, messages = self.x.run(call, self.m)
            entry = {"call": call, "state": mode, "expected": list(expect.statuses),
                     "why": expect.why, "status": status, "messages": messages[-3:]}  # fmt: skip
            self.log.append(entry)
            failure = self.check(call, expect, status, out, messages, logging_on, has_logger)
            if failure is None and status in expect.statuses:
                failure = self.apply(call, status, out)
            if failure is not None:
                entry["failure"] = failure
                return failure
        return None

    def check(self, call, expect, status, out, messages, logging_on, has_logger) -> str | None:
        if status not in expect.statuses:
            return f"status {status}, the model says {expect.statuses} ({expect.why})"
        if call["fn"] == "NullInstance":
            return f"a NULL instance logged {messages}" if messages else None
        if out.get("leak"):
            return f"{out['leak']} blocks from allocateMemory not freed by fmi2FreeInstance"
        logger = has_logger or call["fn"] == "BadInstantiate"  # refusals always get one
        statuses = [s for s, _ in messages]
        if status == ERROR and logger and ERROR not in statuses:
            return "refused without an Error message through the logger"
        if not logger and messages:
            return "messages without a logger"
        if self.m.version == 3 and not logging_on and any(s < ERROR for s in statuses):
            return f"loggingOn = false, but logged {messages}"
        discard_logged = DISCARD in statuses or not logger  # (no logger: nothing to log to)
        if self.m.version == 3 and logging_on and status == DISCARD and not discard_logged:
            return "fmi3Discard with loggingOn = true, but no Discard message"
        if self.m.version == 2 and not logging_on and OK in statuses:
            return f"loggingOn = false, but logged {messages}"
        return None


# ---- the executor: the calls through ctypes --------------------------------------------------
LOG3 = ctypes.CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)
_LIBC = ctypes.CDLL(None)
_LIBC.calloc.restype, _LIBC.calloc.argtypes = c_void_p, [c_size_t, c_size_t]
_LIBC.free.argtypes = [c_void_p]
NULL = None


class Executor:
    """One loaded FMU binary; runs the calls of a sequence on its current instance."""

    V: int  # the FMI version
    P: str  # the functions' prefix
    KINDS: dict  # FMI type -> ctypes element type
    STATE_FUNCTIONS: dict

    def __init__(self, fmu_dir: Path, md) -> None:
        so = next((fmu_dir / "binaries").rglob("*.so"))
        self.lib = ctypes.CDLL(str(so))
        self.dir, self.md = fmu_dir, md
        self.inst: int | None = None
        self.messages: list[list] = []
        self.handles: list[c_void_p] = []
        self.blobs: list[bytes] = []
        self.garbage = (ctypes.c_uint8 * 4096)()  # not an FMU state (no marker)
        self.setup_callbacks()

    def f(self, name: str):
        return getattr(self.lib, self.P + name)

    def i(self):
        return c_void_p(self.inst)

    def call(self, name: str, *args) -> int:
        return int(self.f(name)(self.i(), *args))

    def run(self, call: dict, model: Model) -> tuple[int, dict, list]:
        self.messages = []
        out: dict = {}
        status = getattr(self, "do_" + call["fn"])(call, model, out)
        return status, out, list(self.messages)

    def forget(self) -> None:
        """After a failed sequence: free what it left."""
        if self.inst is not None:
            self.f("FreeInstance")(self.i())
        self.inst = None
        self.handles, self.blobs = [], []

    # -- calls shared by both versions -------------------------------------------------------
    def do_FreeInstance(self, call, model, out) -> int:
        self.f("FreeInstance")(self.i())
        self.inst = None
        self.handles, self.blobs = [], []
        self.after_free(out)
        return OK

    def after_free(self, out: dict) -> None:
        pass

    def do_NullInstance(self, call, model, out) -> int:
        name, args = self.NULL_CALLS[call["which"]]
        res = self.f(name)(c_void_p(NULL), *args)
        return OK if res is None else int(res)

    def do_NotProvided(self, call, model, out) -> int:
        name, args = self.NOT_PROVIDED[call["which"]]
        return self.call(name, *args)

    def do_SetDebugLogging(self, call, model, out) -> int:
        n = 1 if call["null_categories"] else 0
        return self.call("SetDebugLogging", self.boolean(call["on"]), c_size_t(n), NULL)

    def do_ExitInit(self, call, model, out) -> int:
        return self.call("ExitInitializationMode")

    def do_Terminate(self, call, model, out) -> int:
        return self.call("Terminate")

    def do_Reset(self, call, model, out) -> int:
        return self.call("Reset")

    def do_Get(self, call, model, out) -> int:
        vrs = (c_uint32 * max(len(call["refs"]), 1))(*call["refs"])
        n = max(call["n"], len(call["refs"]), 1)
        buf = (self.KINDS[call["kind"]] * n)()
        status = self.values_call("Get" + call["kind"], vrs, call, NULL if call["null"] else buf)
        out["values"] = list(buf)[: call["n"]]
        return status

    def do_Set(self, call, model, out) -> int:
        vrs = (c_uint32 * max(len(call["refs"]), 1))(*call["refs"])
        n = max(call["n"], len(call["values"]), len(call["refs"]), 1)
        t = self.KINDS[call["kind"]]
        buf = (t * n)(*[t(x).value for x in call["values"]])
        return self.values_call("Set" + call["kind"], vrs, call, NULL if call["null"] else buf)

    def do_State(self, call, model, out) -> int:  # noqa: C901 (one branch per operation)
        op, f = call["op"], self.STATE_FUNCTIONS
        i = call.get("handle")
        garbage = c_void_p(ctypes.addressof(self.garbage))
        if op == "get_new":
            h = c_void_p()
            status = self.call(f["get"], ctypes.byref(h))
            if status == OK:
                self.handles.append(h)
            return status
        if op == "get_into":
            before = self.handles[i].value
            status = self.call(f["get"], ctypes.byref(self.handles[i]))
            out["moved"] = self.handles[i].value != before
            return status
        if op == "get_null":
            return self.call(f["get"], NULL)
        if op == "get_garbage":
            return self.call(f["get"], ctypes.byref(garbage))
        if op == "set":
            return self.call(f["set"], self.handles[i])
        if op == "set_garbage":
            return self.call(f["set"], garbage)
        if op == "set_null":
            return self.call(f["set"], c_void_p(NULL))
        if op in ("free", "free_null"):
            return self.call(f["free"], ctypes.byref(self.handles[i]))
        if op == "free_nullptr":
            return self.call(f["free"], NULL)
        if op in ("size", "size_null"):
            size = c_size_t()
            h = self.handles[i] if i is not None else garbage
            status = self.call(f["size"], h, ctypes.byref(size) if op == "size" else NULL)
            out["size"] = size.value
            return status
        if op in ("serialize", "serialize_small", "serialize_null"):
            n = model.serialized_size if op != "serialize_small" else 16
            buf = (ctypes.c_uint8 * n)()
            status = self.call(f["serialize"], self.handles[i],
                               buf if op != "serialize_null" else NULL, c_size_t(n))  # fmt: skip
            if status == OK and op == "serialize":
                self.blobs.append(bytes(buf))
            return status
        blob = self.blobs[call["blob"]] if call.get("blob") is not None else b"x" * 64
        if op == "deserialize_bad":
            bad = call["bad"]
            if bad == "flip":
                b = bytearray(blob)
                b[len(b) // 2] ^= 0x10
                blob = bytes(b)
            elif bad == "short":
                blob = blob[:-1]
            elif bad == "garbage":
                blob = b"x" * 64
        h = c_void_p()
        data = ctypes.create_string_buffer(blob, len(blob))
        arg = NULL if call.get("bad") == "null" else data
        status = self.call(f["deserialize"], arg, c_size_t(len(blob)), ctypes.byref(h))
        if status == OK:
            self.handles.append(h)
        return status


class Executor3(Executor):
    V, P = 3, "fmi3"
    KINDS = {"Float64": c_double, "Int32": ctypes.c_int32, "Int64": ctypes.c_int64,
             "Boolean": c_bool}  # fmt: skip
    STATE_FUNCTIONS = {"get": "GetFMUState", "set": "SetFMUState", "free": "FreeFMUState",
                       "size": "SerializedFMUStateSize", "serialize": "SerializeFMUState",
                       "deserialize": "DeserializeFMUState"}  # fmt: skip
    NOT_PROVIDED = [
        ("EnterEventMode", ()),
        ("EnterStepMode", ()),
        ("EnterConfigurationMode", ()),
        ("EvaluateDiscreteStates", ()),
        ("EnterContinuousTimeMode", ()),
        ("SetTime", (c_double(0.0),)),
        (
            "GetDirectionalDerivative",
            (NULL, c_size_t(0), NULL, c_size_t(0), NULL, c_size_t(0), NULL, c_size_t(0)),
        ),  # fmt: skip
        ("GetOutputDerivatives", (NULL, c_size_t(0), NULL, NULL, c_size_t(0))),
    ]
    NULL_CALLS = [
        ("FreeInstance", ()),
        ("DoStep", (c_double(0.0), c_double(1e-3), c_bool(False), NULL, NULL, NULL, NULL)),
        ("GetFloat64", (NULL, c_size_t(0), NULL, c_size_t(0))),
        ("Reset", ()),
        ("SetFMUState", (c_void_p(NULL),)),
        ("Terminate", ()),
    ]

    def setup_callbacks(self) -> None:
        def log(env, status, category, message):
            self.messages.append([status, (message or b"").decode()])

        self.logger = LOG3(log)
        self.f("InstantiateCoSimulation").restype = c_void_p
        self.f("InstantiateModelExchange").restype = c_void_p
        self.resources = (str(self.dir / "resources") + "/").encode()

    @staticmethod
    def boolean(x) -> c_bool:
        return c_bool(bool(x))

    def instantiate(self, name, token, logging_on, logger, event_mode=False, n_required=0):
        required = (c_uint32 * 1)(1)
        return self.f("InstantiateCoSimulation")(
            name, token, self.resources, c_bool(False), c_bool(logging_on), c_bool(event_mode),
            c_bool(False), required if n_required else NULL, c_size_t(n_required),
            c_void_p(NULL), self.logger if logger else LOG3(), c_void_p(NULL))  # fmt: skip

    def do_Instantiate(self, call, model, out) -> int:
        self.inst = self.instantiate(call["name"].encode(), self.md.guid.encode(),
                                     call["logging_on"], call["logger"])  # fmt: skip
        return OK if self.inst else ERROR

    def do_BadInstantiate(self, call, model, out) -> int:
        kind, token, name = call["kind"], self.md.guid.encode(), b"bad"
        if kind == "model_exchange":
            got = self.f("InstantiateModelExchange")(
                name, token, self.resources, c_bool(False), c_bool(False), c_void_p(NULL),
                self.logger)  # fmt: skip
        else:
            name = {"blank": b" \t", "empty": b"", "null_name": NULL}.get(kind, name)
            token = b"{wrong}" if kind == "token" else token
            got = self.instantiate(name, token, False, True, kind == "event_mode",
                                   1 if kind == "intermediate" else 0)  # fmt: skip
        if got:  # accepted: free it, the model says refused
            self.f("FreeInstance")(c_void_p(got))
            return OK
        return ERROR

    def do_EnterInit(self, call, model, out) -> int:
        stop = call["stop"]
        return self.call("EnterInitializationMode", c_bool(False), c_double(0.0),
                         c_double(call["start"]), c_bool(stop is not None),
                         c_double(0.0 if stop is None else stop))  # fmt: skip

    def do_DoStep(self, call, model, out) -> int:
        flags = [c_bool(), c_bool(), c_bool()]
        last = c_double(NAN)
        refs = [ctypes.byref(x) for x in (*flags, last)]
        status = self.call("DoStep", c_double(call["t"]), c_double(call["h"]), c_bool(False),
                           *([NULL] * 4 if call["null_out"] else refs))  # fmt: skip
        out["flags"], out["last"] = [x.value for x in flags], last.value
        return status

    def values_call(self, name, vrs, call, buf) -> int:
        refs = NULL if call["null"] and not call["refs"] else vrs
        return self.call(name, refs, c_size_t(len(call["refs"])), buf, c_size_t(call["n"]))


class Executor2(Executor):
    V, P = 2, "fmi2"
    KINDS = {"Real": c_double, "Integer": c_int, "Boolean": c_int}
    STATE_FUNCTIONS = {"get": "GetFMUstate", "set": "SetFMUstate", "free": "FreeFMUstate",
                       "size": "SerializedFMUstateSize", "serialize": "SerializeFMUstate",
                       "deserialize": "DeSerializeFMUstate"}  # fmt: skip
    NOT_PROVIDED = [
        ("EnterEventMode", ()),
        ("EnterContinuousTimeMode", ()),
        ("SetTime", (c_double(0.0),)),
        ("CancelStep", ()),
        ("GetDirectionalDerivative", (NULL, c_size_t(0), NULL, c_size_t(0), NULL, NULL)),
        ("SetRealInputDerivatives", (NULL, c_size_t(0), NULL, NULL)),
        ("GetRealOutputDerivatives", (NULL, c_size_t(0), NULL, NULL)),
    ]
    NULL_CALLS = [
        ("FreeInstance", ()),
        ("DoStep", (c_double(0.0), c_double(1e-3), c_int(0))),
        ("GetReal", (NULL, c_size_t(0), NULL)),
        ("Reset", ()),
        ("SetFMUstate", (c_void_p(NULL),)),
        ("Terminate", ()),
    ]

    def setup_callbacks(self) -> None:
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        self.allocated: set[int] = set()

        def log(env, name, status, category, message):
            self.messages.append([status, (message or b"").decode()])

        def allocate(n, size):
            p = _LIBC.calloc(n, size)
            self.allocated.add(p)
            return p

        def release(p):
            if p:
                self.allocated.discard(p)
                _LIBC.free(p)

        self._keep = (fmi2CallbackLoggerTYPE(log), fmi2CallbackAllocateMemoryTYPE(allocate),
                      fmi2CallbackFreeMemoryTYPE(release))  # fmt: skip

        def callbacks(logger: bool, allocator: bool):
            cb = fmi2CallbackFunctions()
            cb.logger = self._keep[0] if logger else fmi2CallbackLoggerTYPE()
            cb.allocateMemory = self._keep[1] if allocator else fmi2CallbackAllocateMemoryTYPE()
            cb.freeMemory = self._keep[2]
            if logger:  # the FMU's logger is variadic: fmpy's native proxy formats it
                addLoggerProxy(ctypes.byref(cb))
            return cb

        self.cb = {(True, True): callbacks(True, True), (False, True): callbacks(False, True),
                   (True, False): callbacks(True, False)}  # fmt: skip
        self.f("Instantiate").restype = c_void_p
        self.resources = (self.dir / "resources").as_uri().encode()

    @staticmethod
    def boolean(x) -> c_int:
        return c_int(1 if x else 0)

    def instantiate(self, name, guid, kind, logging_on, logger=True, allocator=True):
        return self.f("Instantiate")(name, c_int(kind), guid, self.resources,
                                     ctypes.byref(self.cb[(logger, allocator)]), c_int(0),
                                     c_int(1 if logging_on else 0))  # fmt: skip

    def do_Instantiate(self, call, model, out) -> int:
        self.inst = self.instantiate(call["name"].encode(), self.md.guid.encode(), 1,
                                     call["logging_on"], call["logger"])  # fmt: skip
        return OK if self.inst else ERROR

    def do_BadInstantiate(self, call, model, out) -> int:
        kind, guid, name = call["kind"], self.md.guid.encode(), b"bad"
        name = {"blank": b" \t", "empty": b"", "null_name": NULL}.get(kind, name)
        guid = b"{00000000-0000-0000-0000-000000000000}" if kind == "token" else guid
        got = self.instantiate(name, guid, 0 if kind == "model_exchange" else 1, False,
                               allocator=kind != "no_allocator")  # fmt: skip
        if got:
            self.f("FreeInstance")(c_void_p(got))
            return OK
        if model.now.mode == START:
            self.after_free(out)
        return ERROR

    def after_free(self, out: dict) -> None:
        if self.allocated:  # FMI 2.0: the FMU frees what it allocated, its states too
            out["leak"] = len(self.allocated)
            self.allocated.clear()

    def do_Setup(self, call, model, out) -> int:
        stop = call["stop"]
        stop_value = c_double(0.0 if stop is None else stop)
        return self.call("SetupExperiment", c_int(0), c_double(0.0), c_double(call["start"]),
                         c_int(stop is not None), stop_value)  # fmt: skip

    def do_EnterInit(self, call, model, out) -> int:
        return self.call("EnterInitializationMode")

    def do_DoStep(self, call, model, out) -> int:
        return self.call("DoStep", c_double(call["t"]), c_double(call["h"]), c_int(0))

    def do_Status(self, call, model, out) -> int:
        which = call["which"]
        value: ctypes._SimpleCData = c_double(NAN) if which == "real_time" else c_int(7)
        name, kind = {"real_time": ("GetRealStatus", 2), "bool_terminated": ("GetBooleanStatus", 3),
                      "status": ("GetStatus", 0), "integer": ("GetIntegerStatus", 1),
                      "null": ("GetRealStatus", 2)}[which]  # fmt: skip
        status = self.call(name, c_int(kind), NULL if which == "null" else ctypes.byref(value))
        out["value"] = value.value
        return status

    def values_call(self, name, vrs, call, buf) -> int:
        refs = NULL if call["null"] and not call["refs"] else vrs
        return self.call(name, refs, c_size_t(len(call["refs"])), buf)


# ---- the script ------------------------------------------------------------------------------
def run_sequences(fmu_dir: Path, seeds: range, n_calls: int) -> dict:
    version, variables, md = read_variables(fmu_dir)
    executor = (Executor3 if version == 3 else Executor2)(fmu_dir, md)
    summary = {"fmi": version, "fmu": md.coSimulation.modelIdentifier, "sequences": 0,
               "calls": 0, "refused": 0, "discarded": 0, "failures": 0}  # fmt: skip
    for seed in seeds:
        seq = Sequence(Model(version, variables, md), executor, seed)
        failure = seq.run(n_calls)
        summary["sequences"] += 1
        summary["calls"] += len(seq.log)
        summary["refused"] += sum(e["status"] == ERROR for e in seq.log)
        summary["discarded"] += sum(e["status"] == DISCARD for e in seq.log)
        if failure is not None:
            summary["failures"] += 1
            print(json.dumps({"seed": seed, "failure": failure, "sequence": seq.log}), flush=True)
            executor.forget()
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("fmu_dir", type=Path)
    parser.add_argument("--seeds", default="0:200", help="A:B, the seeds A to B - 1")
    parser.add_argument("--calls", type=int, default=25)
    args = parser.parse_args()
    a, b = (int(x) for x in args.seeds.split(":"))
    print(json.dumps({"summary": run_sequences(args.fmu_dir, range(a, b), args.calls)}))


if __name__ == "__main__":
    main()
