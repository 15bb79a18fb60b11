"""The controller: control law (11), update law (12), λ schedules and reference trajectories."""

from vatc.control.law import AdaptiveLaw
from vatc.control.schedules import LambdaSchedule, lambda_expression
from vatc.control.trajectories import Trajectory

__all__ = ["AdaptiveLaw", "LambdaSchedule", "Trajectory", "lambda_expression"]
