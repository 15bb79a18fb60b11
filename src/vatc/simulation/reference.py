"""Deprecated alias of :mod:`vatc.simulation.monolithic` (the closed loop as one CVODES ODE).

"reference" named both the reference trajectory q_d and this run; the module is now
``vatc.simulation.monolithic``. This alias keeps ``from vatc.simulation.reference import
simulate`` working until every caller has moved.
"""

from vatc.simulation.monolithic import (  # noqa: F401
    ATOL,
    RTOL,
    ClosedLoop,
    MeasurementNoise,
    closed_loop,
    simulate,
)
