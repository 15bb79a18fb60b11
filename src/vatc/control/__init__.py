"""The controller: control law (11), update law (12), λ schedules and reference trajectories."""

from __future__ import annotations

# Imported lazily (PEP 562) so that the light parts (the λ schedules' names, LAWS) load
# without casadi: vatc.sweep.options reads them.
from typing import TYPE_CHECKING

from vatc.lazy import lazy_names

if TYPE_CHECKING:
    from vatc.control.law import AdaptiveLaw
    from vatc.control.schedules import LambdaSchedule, lambda_expression
    from vatc.control.trajectories import Trajectory

__getattr__ = lazy_names(
    __name__,
    {
        "AdaptiveLaw": "vatc.control.law",
        "LambdaSchedule": "vatc.control.schedules",
        "Trajectory": "vatc.control.trajectories",
        "lambda_expression": "vatc.control.schedules",
    },
)

__all__ = ["AdaptiveLaw", "LambdaSchedule", "Trajectory", "lambda_expression"]
