"""TOML data to a validated :class:`Scenario`; every error names the file and the key.

The name of a scenario is its file's name (``my.toml`` is ``my``) unless the file sets
``name``; a file may not take the name of a shipped scenario it is not, so the outputs named
after a scenario (figures, recordings) never overwrite another scenario's.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from vatc.control.schedules import LambdaSchedule
from vatc.control.trajectories import Trajectory
from vatc.errors import VatcInputError
from vatc.model.description import ArmDescription
from vatc.model.dynamics import model_of
from vatc.model.spatial import SpatialArmDescription, arm_from_mapping
from vatc.scenarios.files import shipped_names
from vatc.scenarios.scenario import PlantDeviation, Scenario, step_count
from vatc.validate import number, numbers, shallow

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


def scenario_from_mapping(
    data: Mapping, source: str = "<scenario>", *, derive: bool = True
) -> Scenario:
    """Validate TOML data into a :class:`Scenario` (errors name ``source`` and the key);
    ``derive``: as for :func:`validate`."""
    try:
        return validate(data, source, derive=derive)
    except VatcInputError as err:
        raise err.with_source(source) from None


def _number(table: Mapping, key: str, where: str, *, positive: bool = True) -> float:
    if key not in table:
        raise VatcInputError(f"{where}{key}", "a number (missing)")
    return number(table[key], f"{where}{key}", positive=positive)


def _vector(table: Mapping, key: str, where: str, size: int, *, positive: bool = False) -> tuple:
    if key not in table:
        raise VatcInputError(f"{where}{key}", f"an array of {size} numbers (missing)")
    return numbers(table[key], f"{where}{key}", size, positive=positive)


def scenario_name(data: Mapping, source: str) -> str:
    """The file's own ``name``, else the file's name; never a shipped scenario's it is not."""
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip() or "/" in name:
        raise VatcInputError("name", "a non-empty name without '/'", name)
    if name in shipped_names() and source != name:
        raise VatcInputError(
            "name",
            "a name no shipped scenario has (outputs are named after the scenario and would "
            f'overwrite {name!r}\'s): set name = "..." in the file, or rename the file',
            name,
        )
    return name


def _folder(source: str) -> Path | None:
    """The folder a scenario's relative paths (``[model] urdf``) are taken from."""
    path = Path(source)
    return path.parent if path.is_file() else None


def _table(data: Mapping, key: str, allowed: set[str]) -> Mapping:
    table = data.get(key)
    if not isinstance(table, Mapping):
        raise VatcInputError(key, "a table", table)
    for k in table:
        if k not in allowed:
            raise VatcInputError(f"{key}.{k}", "one of " + ", ".join(sorted(allowed)), k)
    return table


def validate(data: Mapping, source: str, *, derive: bool = True) -> Scenario:
    """TOML data to a :class:`Scenario`; errors name the key (the caller adds the file).

    Every cheap check runs before the model is derived (a 50-link file with a wrong length
    is refused at once); a product of valid numbers beyond float range is bad input too.
    ``derive=False`` skips the one check that derives the model (P5: the dynamics linear in
    the unknown θ; half a minute for 50 links): for ``vatc scenario show`` and ``list``,
    which print a file and run nothing; every command that runs the scenario derives it."""
    shallow(data)
    try:
        return _validate(data, source, derive)
    except OverflowError as err:
        raise VatcInputError(
            "scenario", "numbers whose products stay within float range", str(err)
        ) from None


def _validate(data: Mapping, source: str, derive: bool) -> Scenario:
    for key in data:
        if key not in _TOP_KEYS:
            raise VatcInputError(key, "a known key: " + ", ".join(sorted(_TOP_KEYS)), key)
    for key in _REQUIRED:
        if key not in data:
            raise VatcInputError(key, "a value (missing)")
    model = arm_from_mapping(data["model"], relative_to=_folder(source))
    n, l = model.n, model.n_theta  # every cheap check first: the model is derived last
    trajectory = Trajectory.from_mapping(data["trajectory"], n)
    gains = _table(data, "gains", {"kp", "kv", "alpha", "gamma"})
    initial = _table(data, "initial", {"q", "dq", "theta_hat"})
    schedule = LambdaSchedule.from_mapping(data.get("lambda_schedule", {"kind": "none"}))
    horizon = _number(data, "horizon", "")
    step = _number(data, "step", "")
    step_count(horizon, step, "step")
    gamma_bar = _number(data, "gamma_bar", "")
    dq0 = _vector(initial, "dq", "initial.", n) if "dq" in initial else (0.0,) * n
    scenario = Scenario(
        name=scenario_name(data, source),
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
    if not derive:
        return scenario
    try:
        model_of(model)  # rejects a θ the dynamics are not linear in (P5), at load time
    except VatcInputError as err:
        raise err.with_prefix("model") from None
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
