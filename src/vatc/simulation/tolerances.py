"""The CVODES tolerances of the monolithic run, in a module that loads no CasADi.

The simulator (:mod:`vatc.simulation.monolithic`), the ``--ode-rtol``/``--ode-atol`` options
of ``vatc simulate``/``compare`` and a sweep's ``[run]`` defaults read them from here, so
that the light modules (the CLI at ``--help``, the sweep spec) need not import casadi.
"""

from __future__ import annotations

#: relative tolerance of CVODES (``reltol``)
ODE_RTOL = 1e-10
#: absolute tolerance of CVODES (``abstol``)
ODE_ATOL = 1e-10
