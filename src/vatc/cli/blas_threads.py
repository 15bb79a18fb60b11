"""One BLAS thread in the ``vatc`` process, unless the user's environment says otherwise.

Imported by :mod:`vatc.cli` before anything loads numpy: OpenBLAS reads these variables once,
when it is loaded. vatc's matrices are small (at most a few hundred rows), so a BLAS pool
only adds threads that spin against the work on the other cores: a trig q-box box of the
UR5's c2 cost 70 ms with OpenBLAS's default pool on a busy 2-core machine and 18.6 ms with
one thread (docs/benchmarks.md, "Per box"). The Dask workers get the same table
(:data:`vatc.cluster.SINGLE_THREADED`); a variable already set is left as it is.
"""

from __future__ import annotations

import os

from vatc.cluster import SINGLE_THREADED

for _name, _value in SINGLE_THREADED.items():
    os.environ.setdefault(_name, _value)
