"""FMU export: the controller (11)-(12) and the manipulator as FMI 2.0 and FMI 3.0
co-simulation FMUs.

``build_fmus(scenario, out_dir) -> FmuPaths(controller, plant)`` (FMI 2.0), or
``builder.build_fmus_detailed(scenario, out_dir, model_identifier, fmi_versions)``; see
``docs/fmu.md``. Modules: ``variables`` (what the FMUs declare), ``model_description``
(the XML), ``config_header`` (config.h), ``markdown``, ``names`` (safe names per target),
``headers``, ``codegen`` (the CasADi Functions), ``builder``.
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
