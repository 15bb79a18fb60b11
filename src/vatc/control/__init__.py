"""The controller: control law (11), update law (12), λ schedules and reference trajectories."""

from __future__ import annotations

# Imported lazily (PEP 562) so that the light parts (the λ schedules' names, LAWS) load
# without casadi: vatc.sweep.options reads them.
from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from vatc.control.law import AdaptiveLaw
    from vatc.control.schedules import LambdaSchedule, lambda_expression
    from vatc.control.trajectories import Trajectory

_LAZY = {
    "AdaptiveLaw": "vatc.control.law",
    "LambdaSchedule": "vatc.control.schedules",
    "Trajectory": "vatc.control.trajectories",
    "lambda_expression": "vatc.control.schedules",
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(_LAZY[name]), name)


__all__ = ["AdaptiveLaw", "LambdaSchedule", "Trajectory", "lambda_expression"]
