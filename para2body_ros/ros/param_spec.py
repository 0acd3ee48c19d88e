"""
The spec of one ROS parameter of ``sim_node`` and ``carp_release``: :class:`ParamSpec`.

Its accepted values as a phrase and its ``ParameterDescriptor``; the table of them is
:mod:`.parameters` (which exports it too).
"""

from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


@dataclass(frozen=True)
class ParamSpec:
    """
    One ROS parameter of ``sim_node``.

    :ivar name: the parameter name.
    :ivar default: the default value; its Python type (bool, int, float, str) is the type.
    :ivar unit: the SI unit ('' when dimensionless).
    :ivar description: one line for ``ros2 param describe`` and doc/sim_node.md.
    :ivar low: lower end of the range (``None``: no range).
    :ivar high: upper end of the range.
    :ivar low_closed: whether ``low`` itself is accepted.
    :ivar high_closed: whether ``high`` itself is accepted.
    :ivar read_only: set once at start-up (``--ros-args -p`` or a params file).
    :ivar carried_only: may change only while the cargo is carried; a change starts a new run.
    :ivar choices: the accepted strings of a string parameter.
    """

    name: str
    default: object
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_closed: bool = True
    high_closed: bool = True
    read_only: bool = False
    carried_only: bool = False
    choices: tuple = ()
    items: str = ''
    """An array's accepted values as a phrase ('': the reefing stages')."""

    @property
    def is_array(self):
        """Return whether this is a double-array parameter (its default is a list)."""
        return isinstance(self.default, list)

    def accepted(self):
        """Return the accepted values as a phrase, e.g. ``'in (0, 1] s'``."""
        if self.is_array:
            return self.items or ('a list of finite numbers, one per reefing stage (as long as '
                                  'the other reefing_stage_* lists that are set); [] for the '
                                  "report's single stage")
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.low is None:
            return 'true or false' if isinstance(self.default, bool) else 'any value'
        lo = '[' if self.low_closed else '('
        hi = ']' if self.high_closed else ')'
        return f'{lo}{self.low:g}, {self.high:g}{hi} {self.unit}'.rstrip()

    def descriptor(self):
        """Return the ``ParameterDescriptor`` (description, range with step 0, read-only)."""
        text = self.description
        if self.unit:
            text += f' [{self.unit}]'
        text += f'; accepted {self.accepted()}'
        if self.carried_only:
            text += '; changes only while carried (starts a new run)'
        descriptor = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.choices or self.is_array:
            descriptor.additional_constraints = self.accepted()
        if self.low is None or isinstance(self.default, bool):
            pass
        elif isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.low), to_value=int(self.high), step=0)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        return descriptor
