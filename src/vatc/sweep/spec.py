"""A sweep spec: a base scenario, axes over its keys, what to run per point, what to keep.

A spec is a TOML file (shipped specs live in ``vatc/sweep/specs``, ``vatc sweep list``)::

    name = "gain-grid"
    description = "IAE of both laws over kp and the amplitude"
    scenario = "paper"                 # a shipped scenario or a path (relative to the spec)
    set = { horizon = 5.0 }            # fixed settings of every point (dotted keys)

    [[axes]]                           # grid axes: their Cartesian product
    key = "gains.kp"                   # a scenario key as for --set KEY=VALUE, or run.<option>
    logspace = { start = 1, stop = 3, num = 5 }   # or values = [...], linspace = {...}

    [[axes]]                           # an axis of cases: each sets several keys at once
    key = "deviation"                  # the column of the case's label
    cases = [{ label = "none" }, { label = "m1 + 10 %", "plant.parameters.m1" = 1.1 }]

    [random]                           # Monte-Carlo draws, ``samples`` per grid point
    samples = 100
    seed = 1
    [[random.draws]]
    key = "plant.parameters.m1"
    distribution = "uniform"           # uniform (low, high), normal (mean, std), integers
    low = 0.8
    high = 1.2
    relative = true                    # the draw multiplies the base scenario's value

    [run]
    what = "compare"                   # simulate | compare | cosim | verify
    laws = ["variant", "traditional"]  # variant (the scenario's λ), traditional, sigma
    metrics = ["iae", "settling_time"] # kept per law (default: all)

    [report]
    histograms = ["variant.iae"]
    [report.heatmap]                   # IAE variant / IAE traditional over two grid axes
    x = "gains.kp"
    y = "deviation"
    metric = "variant.iae"
    over = "traditional.iae"

Keys under ``run.`` (``run.seed``, ``run.dq_noise``, ``run.sigma``) make an axis or a draw of
an option of the run rather than of the scenario. A scenario key may index an array, 1-based
as for ``--set`` (``model.links[2].m``, ``initial.q[1]``); its index must have a place in the
base scenario with ``set`` applied. Errors name the spec file and the key.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

from vatc.errors import VatcInputError
from vatc.scenarios import scenario_text
from vatc.scenarios import shipped_names as shipped_scenarios
from vatc.scenarios.files import shipped_in, toml_text
from vatc.scenarios.overrides import Setting, apply_overrides, check_key, key_parts
from vatc.sweep.definition import Axis, Draw, SweepSpec
from vatc.sweep.options import RUN_NUMBERS, finite_number, parse_run
from vatc.sweep.points import check_first_point

_SPECS = resources.files("vatc.sweep").joinpath("specs")

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_TOP = {"name", "description", "scenario", "set", "axes", "random", "run", "report"}
_AXIS = {"key", "values", "linspace", "logspace", "cases", "label"}
_DRAW = {"key", "distribution", "low", "high", "mean", "std", "relative", "label"}
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "integers": ("low", "high")}
MAX_POINTS = 10_000_000


def shipped_names() -> list[str]:
    """Names of the sweep specs shipped inside the package."""
    return shipped_in(_SPECS)


def spec_text(name_or_path: str) -> tuple[str, str, Path | None]:
    """(source label, TOML text, folder of the file or None if shipped)."""
    return toml_text(name_or_path, _SPECS, "spec", "sweep")


def load_spec(name_or_path: str) -> SweepSpec:
    """Read and validate a sweep spec; errors name the file and the key."""
    source, text, folder = spec_text(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise VatcInputError("toml", "valid TOML", str(err), source) from None
    try:
        spec = _parse(data, source, text, folder)
    except VatcInputError as err:
        raise (err if err.source else err.with_source(source)) from None
    check_first_point(spec)
    return spec


def flatten(table: Mapping, prefix: str = "") -> list[tuple[str, object]]:
    """A (nested) TOML table as (dotted key, leaf value) pairs."""
    out: list[tuple[str, object]] = []
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out += flatten(value, dotted + ".")
        else:
            out.append((dotted, value))
    return out


def _parse(data: Mapping, source: str, text: str, folder: Path | None) -> SweepSpec:
    for key in data:
        if key not in _TOP:
            raise VatcInputError(key, "a known key: " + ", ".join(sorted(_TOP)), key)
    scenario = data.get("scenario", "paper")
    if not isinstance(scenario, str):
        raise VatcInputError("scenario", "a shipped scenario name or a path", scenario)
    if (
        scenario not in shipped_scenarios()
        and folder is not None
        and not Path(scenario).is_absolute()
    ):
        scenario = str(folder / scenario)
    try:
        _, base_text = scenario_text(scenario)
        base = tomllib.loads(base_text)
    except tomllib.TOMLDecodeError as err:
        raise VatcInputError("scenario", "a valid TOML scenario", str(err), source) from None
    except VatcInputError as err:
        raise VatcInputError("scenario", err.expected, err.got, source) from None
    fixed = data.get("set", {})
    if not isinstance(fixed, Mapping):
        raise VatcInputError("set", "a table of scenario key = value", fixed)
    settings = tuple(flatten(fixed))
    for key, _ in settings:
        check_key(key, f"set.{key}", source)
    axes = _axes(data.get("axes", []))
    draws, samples, seed = _random(data.get("random"))
    keys = [a.key for a in axes] + [d.key for d in draws]
    for key in keys:
        if keys.count(key) > 1:
            raise VatcInputError("axes", "each key varied once", key)
    run = parse_run(data.get("run", {}))
    set_keys = [k for a in axes for case in a.cases for k, _ in case] + keys
    for key in set_keys:
        if key.startswith("run.") and key[4:] not in RUN_NUMBERS:
            raise VatcInputError(key, "run." + " | run.".join(RUN_NUMBERS), key)
    _check_places(base, settings, axes, draws, source)
    report = data.get("report", {})
    if not isinstance(report, Mapping):
        raise VatcInputError("report", "a table", report)
    spec = SweepSpec(
        name=str(data.get("name", Path(source).stem)),
        description=str(data.get("description", "")),
        scenario=scenario,
        base=base,
        settings=settings,
        axes=axes,
        draws=draws,
        samples=samples,
        seed=seed,
        run=run,
        report=report,
        source=source,
        text=text,
    )
    if spec.size > MAX_POINTS:
        raise VatcInputError("axes", f"at most {MAX_POINTS} points", spec.size)
    _check_report(spec)
    return spec


def _check_places(
    base: Mapping, settings: Sequence, axes: Sequence[Axis], draws: Sequence[Draw], source: str
) -> None:
    """Every scenario key of the spec has a place in the base scenario with ``set`` applied:
    an index (``model.links[3].m``) within its array, no table key on an array. The error
    names the spec file and the field of the key (``axes[0].key``)."""

    def placed(table: Mapping, field: str, key: str, value: object) -> dict:
        if key.startswith("run."):
            return dict(table)
        setting = Setting(f"{source}: {field}", f"{key}={value}", key_parts(key), value)
        return apply_overrides(table, [setting])

    table = dict(base)
    for key, value in settings:
        table = placed(table, f"set.{key}", key, value)
    for i, axis in enumerate(axes):
        for j, case in enumerate(axis.cases):
            changed = table
            for key, value in case:
                changed = placed(changed, f"axes[{i}].cases[{j}].{key}", key, value)
        if not axis.cases:
            placed(table, f"axes[{i}].key", axis.key, axis.values[0])
    for i, draw in enumerate(draws):
        placed(table, f"random.draws[{i}].key", draw.key, draw.params[0])


def _space(table: object, field: str) -> tuple[float, float, int]:
    if not isinstance(table, Mapping) or set(table) != {"start", "stop", "num"}:
        raise VatcInputError(field, "a table { start = ..., stop = ..., num = ... }", table)
    num = int(finite_number(table["num"], f"{field}.num", integer=True))
    if num < 1:
        raise VatcInputError(f"{field}.num", "a positive integer", num)
    return (
        finite_number(table["start"], f"{field}.start"),
        finite_number(table["stop"], f"{field}.stop"),
        num,
    )


def _tables(items: object, where: str, allowed: set[str]) -> list[tuple[str, Mapping, str]]:
    """(field, table, key) of each table of an array such as [[axes]]: tables with a dotted
    ``key`` and only ``allowed`` keys."""
    if not isinstance(items, Sequence) or isinstance(items, str):
        raise VatcInputError(where, "an array of tables", items)
    out = []
    for i, item in enumerate(items):
        field = f"{where}[{i}]"
        if not isinstance(item, Mapping):
            raise VatcInputError(field, "a table with a key", item)
        for k in item:
            if k not in allowed:
                raise VatcInputError(f"{field}.{k}", "one of " + ", ".join(sorted(allowed)), k)
        out.append((field, item, check_key(item.get("key"), f"{field}.key", "")))
    return out


def _axes(items: object) -> tuple[Axis, ...]:
    out = []
    for where, item, key in _tables(items, "axes", _AXIS):
        given = [k for k in ("values", "linspace", "logspace", "cases") if k in item]
        if len(given) != 1:
            raise VatcInputError(where, "exactly one of values, linspace, logspace, cases", given)
        if "cases" in item:
            labels, cases = _cases(item["cases"], f"{where}.cases")
            out.append(Axis(key, labels, str(item.get("label", "")), cases))
            continue
        if "values" in item:
            values = item["values"]
            if not isinstance(values, Sequence) or isinstance(values, str) or not values:
                raise VatcInputError(f"{where}.values", "a non-empty array", values)
            values = tuple(values)
        else:
            import numpy as np

            kind = given[0]
            start, stop, num = _space(item[kind], f"{where}.{kind}")
            grid = np.linspace(start, stop, num)
            values = tuple(float(v) for v in (grid if kind == "linspace" else 10.0**grid))
        out.append(Axis(key=key, values=values, label=str(item.get("label", ""))))
    return tuple(out)


def _cases(items: object, where: str) -> tuple[tuple, tuple]:
    if not isinstance(items, Sequence) or isinstance(items, str) or not items:
        raise VatcInputError(where, "a non-empty array of tables", items)
    labels, cases = [], []
    for i, case in enumerate(items):
        if not isinstance(case, Mapping) or not isinstance(case.get("label"), str):
            raise VatcInputError(f"{where}[{i}]", "a table with a label and settings", case)
        if case["label"] in labels:
            raise VatcInputError(f"{where}[{i}].label", "a label used once", case["label"])
        labels.append(case["label"])
        settings = flatten({k: v for k, v in case.items() if k != "label"})
        for key, _ in settings:
            check_key(key, f"{where}[{i}].{key}", "")
        cases.append(tuple(settings))
    return tuple(labels), tuple(cases)


def _random(table: object) -> tuple[tuple[Draw, ...], int, int]:
    if table is None:
        return (), 0, 0
    if not isinstance(table, Mapping):
        raise VatcInputError("random", "a table with samples, seed and [[random.draws]]", table)
    for k in table:
        if k not in {"samples", "seed", "draws"}:
            raise VatcInputError(f"random.{k}", "one of draws, samples, seed", k)
    samples = int(finite_number(table.get("samples", 0), "random.samples", integer=True))
    if samples < 1:
        raise VatcInputError("random.samples", "a positive integer", samples)
    seed = int(finite_number(table.get("seed", 0), "random.seed", integer=True))
    items = table.get("draws", [])
    if not items:
        raise VatcInputError("random.draws", "a non-empty array of tables", items)
    draws = []
    for where, item, key in _tables(items, "random.draws", _DRAW):
        dist = item.get("distribution")
        if dist not in DISTRIBUTIONS:
            raise VatcInputError(f"{where}.distribution", " | ".join(DISTRIBUTIONS), dist)
        names = DISTRIBUTIONS[dist]
        extra = set(item) - {"key", "distribution", "relative", "label", *names}
        if extra:
            raise VatcInputError(f"{where}.{sorted(extra)[0]}", f"{dist}: {', '.join(names)}")
        params = tuple(
            float(finite_number(item.get(n), f"{where}.{n}", integer=dist == "integers"))
            for n in names
        )
        if dist != "normal" and params[1] < params[0]:
            raise VatcInputError(f"{where}.high", f"at least low = {params[0]}", params[1])
        if dist == "normal" and params[1] < 0:
            raise VatcInputError(f"{where}.std", "a non-negative number", params[1])
        relative = item.get("relative", False)
        if not isinstance(relative, bool):
            raise VatcInputError(f"{where}.relative", "true or false", relative)
        draws.append(Draw(key, dist, params, relative, str(item.get("label", ""))))  # type: ignore[arg-type]
    return tuple(draws), samples, seed


def _check_report(spec: SweepSpec) -> None:
    allowed = {"heatmap", "histograms", "table"}
    for k in spec.report:
        if k not in allowed:
            raise VatcInputError(f"report.{k}", "one of " + ", ".join(sorted(allowed)), k)
    columns = set(spec.metric_columns()) | {"status", "wall_time"}
    heat = spec.report.get("heatmap")
    if heat is not None:
        if not isinstance(heat, Mapping) or not {"x", "y", "metric"} <= set(heat):
            raise VatcInputError("report.heatmap", "a table with x, y, metric (and over)", heat)
        for k in ("x", "y"):
            if heat[k] not in [a.key for a in spec.axes]:
                raise VatcInputError(f"report.heatmap.{k}", "a grid axis key", heat[k])
        for k in ("metric", "over"):
            if k in heat and heat[k] not in columns:
                raise VatcInputError(f"report.heatmap.{k}", "a metric column", heat[k])
    for k in ("histograms", "table"):
        names = spec.report.get(k, [])
        if not isinstance(names, Sequence) or any(n not in columns for n in names):
            raise VatcInputError(f"report.{k}", "an array of metric columns", names)


__all__ = ["Axis", "Draw", "SweepSpec", "flatten", "load_spec", "shipped_names", "spec_text"]
