"""
The two-body parachute-cargo model of Natick TR 69-80-AD, with no ROS dependency.

Import what you need from here::

    from para2body_ros.physics import Simulator, table1
    sim = Simulator(table1.case(1))
    trajectory = sim.run(1e-3)
    print(trajectory.event(EventKind.EQUILIBRIUM).sample.z_c)

Everything is SI in the report's frame (x forward, z down); :mod:`.units` converts.
"""

from . import table1
from .config import AirdropConfig, FIELDS, MOMENTUM_FORMS
from .errors import CommandRejectedError, InvalidConfigError, Para2BodyError, SimulationError
from .simulator import Event, EventKind, Phase, Sample, Simulator, Trajectory

__all__ = [
    'AirdropConfig', 'CommandRejectedError', 'Event', 'EventKind', 'FIELDS',
    'InvalidConfigError', 'MOMENTUM_FORMS', 'Para2BodyError', 'Phase', 'Sample',
    'SimulationError', 'Simulator', 'Trajectory', 'table1',
]
