"""FMU export: the controller (11)-(12) and the manipulator as FMI 2.0 co-simulation FMUs.

``build_fmus(scenario, out_dir) -> FmuPaths(controller, plant)``; see ``docs/fmu.md``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["FmuBuildError", "FmuPaths", "build_fmus"]


def __getattr__(name: str) -> Any:
    # lazy: importing the package (e.g. for a submodule) must not load casadi and fmpy
    if name in __all__:
        from vatc.fmu_build import builder

        return getattr(builder, name)
    raise AttributeError(name)
