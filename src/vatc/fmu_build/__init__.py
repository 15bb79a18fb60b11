"""FMU export: the controller (11)-(12) and the manipulator as FMI 2.0 co-simulation FMUs.

``build_fmus(scenario, out_dir) -> FmuPaths(controller, plant)``; see ``docs/fmu.md``.
"""

from vatc.fmu_build.builder import FmuBuildError, FmuPaths, build_fmus

__all__ = ["FmuBuildError", "FmuPaths", "build_fmus"]
