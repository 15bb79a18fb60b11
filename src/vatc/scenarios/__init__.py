"""Scenarios: everything one run needs, read from a TOML file.

A scenario holds the model, the reference trajectory, the gains kp, kv, α, Γ, the initial
state (q, q̇, θ̂), the λ schedule, the horizon, the communication step, the operating bound γ̄
of A2, and optionally how the true plant differs from the model (``[plant]``). Shipped
scenarios live beside this file (``paper.toml``, ``paper-literal.toml``, ...; ``vatc scenario
list``); the CLI takes a shipped name or a path. See ``vatc scenario show paper``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from vatc.control.schedules import LambdaSchedule
from vatc.control.trajectories import Trajectory
from vatc.errors import VatcInputError
from vatc.model.description import ArmDescription
from vatc.model.dynamics import model_of
from vatc.model.spatial import SpatialArmDescription, arm_from_mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DEFAULT = "paper"
_TOP_KEYS = {
    "name",
    "description",
    "horizon",
    "step",
    "gamma_bar",
    "model",
    "trajectory",
    "gains",
    "initial",
    "lambda_schedule",
    "plant",
}
_REQUIRED = ("horizon", "step", "gamma_bar", "model", "trajectory", "gains", "initial")


@dataclass(frozen=True)
class PlantDeviation:
    """How the true plant differs from the controller's model (robustness studies).

    ``parameters``: true values of some parameters by name (e.g. ``{"m1": 1.1}``: a 10% error
    in a known parameter). ``disturbance_amplitude``, ``disturbance_omega``: a bounded torque
    disturbance d(t) = amplitude ⊙ sin(ω t) added to τ at the plant.
    """

    parameters: Mapping[str, float] = field(default_factory=dict)
    disturbance_amplitude: tuple[float, ...] = ()
    disturbance_omega: float = 0.0

    def has_disturbance(self) -> bool:
        return any(a != 0 for a in self.disturbance_amplitude)


@dataclass(frozen=True)
class Scenario:
    """One run of the closed loop. Field names follow the paper's symbols."""

    name: str
    model: ArmDescription | SpatialArmDescription
    trajectory: Trajectory
    kp: float
    kv: float
    alpha: float
    gamma: tuple[float, ...]
    q0: tuple[float, ...]
    dq0: tuple[float, ...]
    theta_hat0: tuple[float, ...]
    lambda_schedule: LambdaSchedule
    horizon: float
    step: float
    gamma_bar: float
    plant: PlantDeviation = field(default_factory=PlantDeviation)
    description: str = ""
    source: str = ""

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def plant_model(self) -> ArmDescription | SpatialArmDescription:
        """The true plant: the model with ``[plant].parameters`` applied."""
        if not self.plant.parameters:
            return self.model
        return self.model.with_parameters(**dict(self.plant.parameters))

    @property
    def n_steps(self) -> int:
        """Number of communication steps over the horizon."""
        return int(round(self.horizon / self.step))


def shipped_names() -> list[str]:
    """Names of the scenarios shipped inside the package."""
    return sorted(
        p.name[: -len(".toml")]
        for p in resources.files(__name__).iterdir()
        if p.name.endswith(".toml")
    )


def scenario_text(name_or_path: str | None) -> tuple[str, str]:
    """(source label, TOML text) of a shipped name or a path; ``None`` is the default."""
    name_or_path = name_or_path or DEFAULT
    if name_or_path in shipped_names():
        return name_or_path, resources.files(__name__).joinpath(f"{name_or_path}.toml").read_text()
    path = Path(name_or_path)
    if not path.is_file():
        raise VatcInputError(
            "scenario",
            f"a shipped name ({', '.join(shipped_names())}) or the path of a TOML file",
            name_or_path,
        )
    try:
        return str(path), path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise VatcInputError(
            "scenario", "a readable UTF-8 TOML file", str(err), str(path)
        ) from None


def load_scenario(name_or_path: str | None = None) -> Scenario:
    """Read and validate a scenario; errors name the file and the key."""
    source, text = scenario_text(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise VatcInputError("toml", "valid TOML", str(err), source) from None
    return scenario_from_mapping(data, source)


def scenario_from_mapping(data: Mapping, source: str = "<scenario>") -> Scenario:
    """Validate TOML data into a :class:`Scenario` (errors name ``source`` and the key)."""
    try:
        return _parse(data, source)
    except VatcInputError as err:
        raise err.with_source(source) from None


def _number(table: Mapping, key: str, where: str, *, positive: bool = True) -> float:
    if key not in table:
        raise VatcInputError(f"{where}{key}", "a number (missing)")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise VatcInputError(f"{where}{key}", "a finite number", value)
    if positive and value <= 0:
        raise VatcInputError(f"{where}{key}", "a positive number", value)
    return float(value)


def _vector(table: Mapping, key: str, where: str, size: int, *, positive: bool = False) -> tuple:
    if key not in table:
        raise VatcInputError(f"{where}{key}", f"an array of {size} numbers (missing)")
    value = table[key]
    if isinstance(value, (int, float)) and not isinstance(value, bool) and size == 1:
        value = [value]
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != size:
        raise VatcInputError(f"{where}{key}", f"an array of {size} numbers", value)
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise VatcInputError(f"{where}{key}", f"an array of {size} finite numbers", value)
        if positive and x <= 0:
            raise VatcInputError(f"{where}{key}", f"an array of {size} positive numbers", value)
        out.append(float(x))
    return tuple(out)


def _table(data: Mapping, key: str, allowed: set[str]) -> Mapping:
    table = data.get(key)
    if not isinstance(table, Mapping):
        raise VatcInputError(key, "a table", table)
    for k in table:
        if k not in allowed:
            raise VatcInputError(f"{key}.{k}", "one of " + ", ".join(sorted(allowed)), k)
    return table


def _folder(source: str) -> Path | None:
    """The folder a scenario's relative paths (``[model] urdf``) are taken from."""
    path = Path(source)
    return path.parent if path.is_file() else None


def _parse(data: Mapping, source: str) -> Scenario:
    for key in data:
        if key not in _TOP_KEYS:
            raise VatcInputError(key, "a known key: " + ", ".join(sorted(_TOP_KEYS)), key)
    for key in _REQUIRED:
        if key not in data:
            raise VatcInputError(key, "a value (missing)")
    model = arm_from_mapping(data["model"], relative_to=_folder(source))
    try:
        model_of(model)  # rejects a θ the dynamics are not linear in (P5), at load time
    except VatcInputError as err:
        raise err.with_prefix("model") from None
    n, l = model.n, model.n_theta
    trajectory = Trajectory.from_mapping(data["trajectory"], n)
    gains = _table(data, "gains", {"kp", "kv", "alpha", "gamma"})
    initial = _table(data, "initial", {"q", "dq", "theta_hat"})
    schedule = LambdaSchedule.from_mapping(data.get("lambda_schedule", {"kind": "none"}))
    horizon = _number(data, "horizon", "")
    step = _number(data, "step", "")
    if step > horizon:
        raise VatcInputError("step", f"a step no longer than the horizon ({horizon} s)", step)
    if abs(horizon / step - round(horizon / step)) > 1e-9 * (horizon / step):
        # the output grid k·step must end at the horizon (simulation, FMU steps)
        raise VatcInputError("step", f"a step that divides the horizon ({horizon} s)", step)
    gamma_bar = _number(data, "gamma_bar", "")
    dq0 = _vector(initial, "dq", "initial.", n) if "dq" in initial else (0.0,) * n
    scenario = Scenario(
        name=str(data.get("name", Path(source).stem)),
        description=str(data.get("description", "")),
        model=model,
        trajectory=trajectory,
        kp=_number(gains, "kp", "gains."),
        kv=_number(gains, "kv", "gains."),
        alpha=_number(gains, "alpha", "gains."),
        gamma=_vector(gains, "gamma", "gains.", l, positive=True),
        q0=_vector(initial, "q", "initial.", n),
        dq0=dq0,
        theta_hat0=_vector(initial, "theta_hat", "initial.", l),
        lambda_schedule=schedule,
        horizon=horizon,
        step=step,
        gamma_bar=gamma_bar,
        plant=_parse_plant(data.get("plant", {}), model),
        source=source,
    )
    peak_speed, _ = trajectory.speed_bounds(horizon)
    if peak_speed >= gamma_bar:
        raise VatcInputError(
            "trajectory",
            f"a reference whose peak speed ‖q̇_d‖ stays below gamma_bar = {gamma_bar} rad/s "
            "(assumption A2)",
            round(peak_speed, 6),
        )
    return scenario


def _parse_plant(table: Mapping, model: ArmDescription | SpatialArmDescription) -> PlantDeviation:
    if not isinstance(table, Mapping):
        raise VatcInputError("plant", "a table", table)
    for k in table:
        if k not in {"parameters", "disturbance"}:
            raise VatcInputError(f"plant.{k}", "one of disturbance, parameters", k)
    params = table.get("parameters", {})
    if not isinstance(params, Mapping):
        raise VatcInputError("plant.parameters", "a table of parameter = value", params)
    try:
        model.with_parameters(**dict(params))
    except VatcInputError as err:
        raise err.with_prefix("plant.parameters") from None
    dist = table.get("disturbance", {})
    if not isinstance(dist, Mapping):
        raise VatcInputError("plant.disturbance", "a table with amplitude and omega", dist)
    for k in dist:
        if k not in {"amplitude", "omega"}:
            raise VatcInputError(f"plant.disturbance.{k}", "one of amplitude, omega", k)
    if not dist:
        return PlantDeviation(parameters=dict(params))
    return PlantDeviation(
        parameters=dict(params),
        disturbance_amplitude=_vector(dist, "amplitude", "plant.disturbance.", model.n),
        disturbance_omega=_number(dist, "omega", "plant.disturbance.", positive=False),
    )
