"""
The two-body parachute-cargo model of Natick TR 69-80-AD, with no ROS dependency.

Import what you need from here::

    from para2body_ros.physics import Simulator, table1
    sim = Simulator(table1.case(1))
    trajectory = sim.run(1e-3)
    print(trajectory.event(EventKind.EQUILIBRIUM).sample.z_c)

Everything is SI. :class:`Simulator` is the report's planar model in its frame (x forward,
z down); :class:`SpatialSimulator` the same drop in three dimensions in the drop zone's ENU
frame, in the winds of :mod:`.wind` and the atmospheres of :mod:`.atmosphere`; :mod:`.batch`
and :mod:`.spatial_batch` fly many configurations at once; :mod:`.units` converts.
"""

from . import table1
from .config import AirdropConfig, FIELDS, MOMENTUM_FORMS
from .errors import CommandRejectedError, InvalidConfigError, Para2BodyError, SimulationError
from .simulator import Event, EventKind, Phase, Sample, Simulator, Trajectory
from .spatial import SpatialSimulator, Touchdown

__all__ = [
    'AirdropConfig', 'CommandRejectedError', 'Event', 'EventKind', 'FIELDS',
    'InvalidConfigError', 'MOMENTUM_FORMS', 'Para2BodyError', 'Phase', 'Sample',
    'SimulationError', 'Simulator', 'SpatialSimulator', 'Touchdown', 'Trajectory', 'table1',
]
