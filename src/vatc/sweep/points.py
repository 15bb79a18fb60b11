"""The points of a sweep: every combination of the grid axes, times the random samples.

Each point is the base scenario's raw table with the spec's fixed ``set`` and the point's
values applied (:func:`vatc.scenarios.overrides.apply_overrides`), the run options with the
point's ``run.*`` values, and a hash of both: the point's identity in the results
(``--resume`` skips a point whose hash is already in the output folder, whatever its index).

The random draws are one table of ``samples`` rows drawn with ``numpy.random.default_rng(seed)``
in the order of ``[[random.draws]]``; every grid point uses the same rows (common random
numbers), so the grid points differ only by the grid's values.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from vatc.errors import VatcInputError
from vatc.scenarios.overrides import apply_overrides, covers, key_parts, lookup, settings_of
from vatc.sweep.definition import SweepSpec

FORMAT = 1  # bump when a point's hash must change meaning
_NOT_RUN = ("name", "description")  # table keys that do not change a run


@dataclass(frozen=True)
class Point:
    """One point: its ``index`` in the sweep, the varied ``values`` (key -> value), its
    ``hash``, the resolved raw scenario table and run options (plain data,
    :meth:`vatc.sweep.options.RunOptions.to_mapping`)."""

    index: int
    values: dict
    hash: str
    scenario: dict
    run: dict
    source: str

    def payload(self) -> dict:
        """What a worker needs (plain data: it travels to the Dask workers)."""
        return {
            "index": self.index,
            "values": self.values,
            "hash": self.hash,
            "scenario": self.scenario,
            "run": self.run,
            "source": self.source,
        }


def point_hash(scenario: Mapping, run: Mapping) -> str:
    """sha256 of the resolved scenario table (without name and description) and run options."""
    table = {k: v for k, v in scenario.items() if k not in _NOT_RUN}
    run = {k: v for k, v in run.items() if k != "metrics"}  # the same run, other columns kept
    text = json.dumps({"format": FORMAT, "scenario": table, "run": run}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def base_value(spec: SweepSpec, key: str) -> object:
    """The value a relative draw multiplies: the key in the base table with ``set`` applied;
    for ``plant.parameters.<p>`` not set there, the model's parameter p."""
    table = apply_overrides(spec.base, settings_of(spec.settings, "sweep base"))
    if key.startswith("run."):
        value = spec.run.to_mapping().get(key[4:])
    else:
        value = lookup(table, key)
    if value is None and key.startswith("plant.parameters."):
        from vatc.model import ArmDescription

        try:
            model = ArmDescription.from_mapping(table["model"])
            value = model.parameter_values().get(key.split(".")[-1])
        except (VatcInputError, KeyError):
            value = None
    return value


def _scaled(base: object, factor: float, key: str) -> object:
    if isinstance(base, bool) or not isinstance(base, (int, float, list)):
        raise VatcInputError(key, "a number (or array) in the base scenario to scale", base)
    if isinstance(base, list):
        return [float(b) * factor for b in base]
    return float(base) * factor


def draw_table(spec: SweepSpec) -> list[list[object]]:
    """``samples`` rows of the draws' values (one column per draw), seeded."""
    if not spec.draws:
        return [[]]
    rng = np.random.default_rng(spec.seed)
    columns = []
    for draw in spec.draws:
        a, b = draw.params
        if draw.distribution == "uniform":
            raw = rng.uniform(a, b, spec.samples)
        elif draw.distribution == "normal":
            raw = rng.normal(a, b, spec.samples)
        else:
            raw = rng.integers(int(a), int(b) + 1, spec.samples).astype(float)
        if draw.relative:
            base = base_value(spec, draw.key)
            columns.append([_scaled(base, float(x), draw.key) for x in raw])
        elif draw.distribution == "integers":
            columns.append([int(x) for x in raw])
        else:
            columns.append([float(x) for x in raw])
    return [list(row) for row in zip(*columns, strict=True)]


def expand(spec: SweepSpec) -> Iterator[Point]:
    """Every point of ``spec``, in order: the grid (last axis fastest), then the samples."""
    draws = draw_table(spec)
    keys = spec.keys
    index = 0
    for grid in itertools.product(*(a.values for a in spec.axes)):
        for sample in draws:
            values = dict(zip(keys, [*grid, *sample], strict=True))
            yield resolve(spec, index, values)
            index += 1


def resolve(spec: SweepSpec, index: int, values: Mapping) -> Point:
    """The point with ``values``: scenario table, run options and hash."""
    settings = [s for axis in spec.axes for s in axis.settings(values[axis.key])]
    settings += [(d.key, values[d.key]) for d in spec.draws]
    pairs = [*spec.settings, *[s for s in settings if not _run(s)]]
    table = apply_overrides(spec.base, settings_of(pairs, "sweep point"))
    table["name"] = f"{spec.name}[{index}]"
    run = {**spec.run.to_mapping(), **{k[4:]: v for k, v in settings if _run((k, v))}}
    return Point(index, dict(values), point_hash(table, run), table, run, spec.source)


def _run(setting: tuple[str, object]) -> bool:
    return setting[0].startswith("run.")


def check_first_point(spec: SweepSpec, tries: int = 64) -> None:
    """Exit 2 on a spec none of whose first ``tries`` points validates (an unknown key, a
    wrong type everywhere): the first point's error, naming the keys that set it. A spec with
    some valid points runs; its invalid points become ``error`` rows."""
    from vatc.scenarios import scenario_from_mapping

    first: VatcInputError | None = None
    for point in itertools.islice(expand(spec), tries):
        try:
            scenario_from_mapping(point.scenario, spec.source)
            return
        except VatcInputError as err:
            if first is None:
                varied = [k for k in point.values if covers(key_parts(k), err.field)]
                by = f" (point 0, set by {', '.join(varied)})" if varied else ""
                first = VatcInputError(err.field, err.expected, err.got, spec.source + by)
    if first is not None:
        raise first
