"""vatc: the variant adaptive tracking control of robot manipulators, as software.

The data flow follows the package layout: :mod:`vatc.model` (symbolic dynamics),
:mod:`vatc.control` (laws (11)-(12), schedules, trajectories), :mod:`vatc.scenarios`
(TOML scenario files), :mod:`vatc.simulation`, :mod:`vatc.verification`,
:mod:`vatc.fmu_build` and :mod:`vatc.cosim`.
"""

__version__ = "0.1.0"
