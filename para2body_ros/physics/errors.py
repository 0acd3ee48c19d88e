"""
Exceptions raised by the para2body_ros physics core (and reused by the layers above it).

:class:`Para2BodyError`, their base, lives in :mod:`para2body_ros.errors`; it is imported here
too, where it has always been found.
"""

from para2body_ros.errors import Para2BodyError

__all__ = ['CommandRejectedError', 'ConfigFileError', 'InvalidConfigError', 'Para2BodyError',
           'SimulationError']


class InvalidConfigError(Para2BodyError, ValueError):
    """A configuration value is missing, non-finite or outside its accepted range."""

    def __init__(self, field, value, unit, accepted, given=None):
        """
        Build the message from its parts, so that every such error reads the same.

        :param field: name of the offending configuration field.
        :param value: the rejected value.
        :param unit: unit of the value ('' when dimensionless).
        :param accepted: the accepted range, as a phrase ('> 0', 'in [0, 10]').
        :param given: what the user wrote when it was converted first ('W_c = -100 lbf').
        """
        self.field = field
        self.value = value
        self.unit = unit
        self.accepted = accepted
        self.given = given
        shown = f'{value!r} {unit}'.rstrip()
        if given:
            shown += f' ({given})'
        super().__init__(f'{field} = {shown} is out of range: accepted {accepted}')


class ConfigFileError(InvalidConfigError):
    """A file named by a configuration field cannot be read or used; the message is one line."""

    def __init__(self, field, path, problem, message):
        """
        Describe what is wrong with the file named by ``field``.

        :param field: the field that names the file ('wind_profile_file').
        :param path: the file.
        :param problem: what is wrong and what is accepted, as a phrase.
        :param message: the whole one-line message.
        """
        self.field = field
        self.value = str(path)
        self.unit = ''
        self.accepted = problem
        self.given = None
        self.path = str(path)
        Para2BodyError.__init__(self, message)


class CommandRejectedError(Para2BodyError):
    """A command (release, reefing cut) does not apply in the simulator's current phase."""


class SimulationError(Para2BodyError):
    """The integrated state became non-finite or diverged; carries the time and the state."""

    def __init__(self, reason, t, state):
        """
        Describe a failed step.

        :param reason: what went wrong, as a phrase.
        :param t: simulated time of the last good state, in s.
        :param state: the offending state (sequence of floats).
        """
        self.reason = reason
        self.t = t
        self.state = tuple(float(v) for v in state)
        shown = ', '.join(f'{v:.6g}' for v in self.state)
        super().__init__(f'{reason} at t = {t:.6f} s; state = [{shown}]')
