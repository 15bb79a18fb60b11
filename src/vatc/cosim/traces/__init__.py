"""Traces of a co-simulation in rerun: time series, the arm (2D, or 3D for a URDF arm), a
blueprint. One module per job; where to make a change:

- :mod:`.schema` — what is traced: every entity path with its legend, colour, width and
  the view that shows it, in one table; the views and the blueprint's layout. A new series,
  a legend, a colour, a panel's title or place: here only.
- :mod:`.recording` — :class:`Recording`: sends the schema's series (and the arm) from a
  run's result, the recording's name and properties.
- :mod:`.sinks` — where the traces go: the .rrd file (atomic, full disk), a spawned viewer,
  a running one at ``--connect`` (probed first), and giving up a server that stops reading.
- :mod:`.arm` — the arm's drawings: 2D line strips of a planar arm; a URDF arm in 3D with
  its own meshes.
"""

from vatc.cosim.traces.arm import arm_points, is_spatial, reach, send_arm_3d, view_bounds
from vatc.cosim.traces.recording import Recording
from vatc.cosim.traces.schema import TIMELINE, blueprint, entity, run_views, sim_time_ns
from vatc.cosim.traces.sinks import require_display, viewer_command

__all__ = [
    "TIMELINE",
    "Recording",
    "arm_points",
    "blueprint",
    "entity",
    "is_spatial",
    "reach",
    "require_display",
    "run_views",
    "send_arm_3d",
    "sim_time_ns",
    "view_bounds",
    "viewer_command",
]
