"""The :class:`Scenario` record (one run of the closed loop) and the plant's deviation."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from vatc.control.schedules import LambdaSchedule
from vatc.control.trajectories import Trajectory
from vatc.errors import VatcInputError
from vatc.model.description import ArmDescription
from vatc.model.spatial import SpatialArmDescription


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
    #: (dotted key, what set it: ``--set KEY=VALUE``, ``--step``, ...) of each override, in
    #: the order given (the last one of a key is in force); where the values came from, not
    #: a value: two scenarios that differ only here are equal
    origins: tuple[tuple[str, str], ...] = field(default=(), compare=False)

    def source_of(self, key: str) -> str:
        """What set ``key`` (a dotted key such as ``step``): the last override of it (or of a
        table above it), else the file :attr:`source`; what a refusal found only when the
        scenario runs (its memory estimate) names."""
        for origin, source in reversed(self.origins):
            if key == origin or key.startswith(origin + "."):
                return source
        return self.source

    def grid_origin(self) -> tuple[str, str]:
        """(key, what set it) that a refusal of the grid's size (horizon/step + 1 points)
        names: the step if an override set it, else the horizon if one set that, else the
        file's step."""
        for key in ("step", "horizon"):
            if self.source_of(key) != self.source:
                return key, self.source_of(key)
        return "step", self.source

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
        return step_count(self.horizon, self.step)


def step_count(horizon: float, step: float, field: str = "step") -> int:
    """The number of steps of ``step`` in ``horizon``; the one check that the output grid
    k·step ends at the horizon (simulation, FMU steps). Errors name ``field``."""
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not step > 0:
        raise VatcInputError(field, "a positive step in seconds", step)
    if not math.isfinite(step) or step > horizon:
        raise VatcInputError(field, f"a step no longer than the horizon ({horizon:g} s)", step)
    n_steps = int(round(horizon / step))
    if abs(n_steps * step - horizon) > 1e-9 * max(1.0, horizon):
        raise VatcInputError(field, f"a step that divides the horizon ({horizon:g} s)", step)
    return n_steps
