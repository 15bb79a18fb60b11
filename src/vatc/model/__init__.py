"""The symbolic manipulator model: description, Lagrangian dynamics, P5 regressor, V of (24).

Planar arms (:class:`ArmDescription`) and serial arms read from URDF
(:class:`SpatialArmDescription`) share one :class:`ManipulatorModel` interface.
"""

from vatc.model.description import ArmDescription, Link, paper_arm
from vatc.model.dynamics import ManipulatorModel, model_of
from vatc.model.lyapunov import lyapunov_v
from vatc.model.spatial import SpatialArmDescription, arm_from_mapping

__all__ = [
    "ArmDescription",
    "Link",
    "ManipulatorModel",
    "SpatialArmDescription",
    "arm_from_mapping",
    "lyapunov_v",
    "model_of",
    "paper_arm",
]
