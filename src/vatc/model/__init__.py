"""The symbolic manipulator model: description, Lagrangian dynamics, P5 regressor, V of (24)."""

from vatc.model.description import ArmDescription, Link, paper_arm
from vatc.model.dynamics import ManipulatorModel, model_of
from vatc.model.lyapunov import lyapunov_v

__all__ = ["ArmDescription", "Link", "ManipulatorModel", "lyapunov_v", "model_of", "paper_arm"]
