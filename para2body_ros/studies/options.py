"""
The command-line options the studies share, each spelt, typed and ranged once.

``carp``, ``sweep`` and ``montecarlo`` (and ``optimize``) describe the drop with the same
options: their defaults and accepted ranges are those of the scene
(:data:`~.physics.scenario.QUANTITIES`), so a value one tool takes, another takes too.
"""

from .. import cli
from ..physics.scenario import QUANTITIES


def quantity_type(name):
    """
    Return the argparse type of the scene quantity ``name``: its range, its unit in the message.

    :param name: a key of :data:`~.physics.scenario.QUANTITIES`.
    """
    q = QUANTITIES[name]
    if q.integer:
        return cli.integer_in(int(q.low), int(q.high))
    return cli.bounded_float(q.low, q.high, q.unit, low_closed=q.low_closed,
                             high_closed=q.high_closed)
