"""
The command-line parts the tools share: a parser whose errors are one line, and argument types.

Every refusal is one line, ``<prog>: error: <what>``, naming the value and the accepted range,
exit status 2 (README, "The sweep command"). Standard library only: no ROS, no numpy, so a tool's
``--help`` and its argument errors cost nothing.
"""

import argparse
import math
import os

from .limits import format_count, MAX_STEPS, MAX_WORK  # noqa: F401 - the one step budget

SHOWN_CHARS = 40
"""The longest echo of a bad value; longer ones are cut with their length given."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr, exit status 2."""

    def error(self, message):
        """Print ``<prog>: error: <message>`` on one line and exit 2."""
        self.exit(2, f'{self.prog}: error: {" ".join(str(message).split())}\n')


def brief(text):
    """Return a value as the user wrote it, cut to :data:`SHOWN_CHARS` with its length given."""
    text = str(text).strip()
    if len(text) <= SHOWN_CHARS:
        return text
    return f'{text[:SHOWN_CHARS - 10]}... ({len(text)} characters)'


def shown(text):
    """Return :func:`brief` of a value in quotes, as ``repr`` quotes a short one."""
    text = str(text).strip()
    if len(text) <= SHOWN_CHARS:
        return repr(text)
    return f'{text[:SHOWN_CHARS - 10]!r}... ({len(text)} characters)'


def number(text, what='value'):
    """
    Return ``text`` as a finite float.

    :raises ValueError: a one-line message naming ``what`` and the text.
    """
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ValueError(f'{what} {shown(text)} is not a number') from None
    if not math.isfinite(value):
        raise ValueError(f'{what} {shown(text)} is not finite')
    return value


def positive_float(unit=''):
    """Return an argparse type: a finite number > 0 (``unit`` named in the accepted range)."""
    accepted = f'accepted (0, inf) {unit}'.rstrip()

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{shown(text)} is not a number: {accepted}')
        if not (value > 0.0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: {accepted}')
        return value
    parse.__name__ = 'positive number'
    return parse


def bounded_float(low, high, unit='', *, low_closed=False, high_closed=True):
    """
    Return an argparse type: a finite number in the range from ``low`` to ``high``.

    The range is open or closed at each end as ``low_closed`` and ``high_closed`` say (by
    default ``(low, high]``); ``unit`` is named in the accepted range.
    """
    lo, hi = '[' if low_closed else '(', ']' if high_closed else ')'
    accepted = f'accepted {lo}{low:g}, {high:g}{hi} {unit}'.rstrip()

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{shown(text)} is not a number: {accepted}')
        above = value >= low if low_closed else value > low
        below = value <= high if high_closed else value < high
        if not (above and below and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: {accepted}')
        return value
    parse.__name__ = 'number'
    return parse


step_size = positive_float('s')
"""The argparse type of an integration step (``--dt``), in s; see also :func:`check_steps`."""


def positive_int(text):
    """Argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{shown(text)} is not an integer: accepted 1 or more')
    if value < 1:
        raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: accepted 1 or more')
    return value


def integer_in(low, high):
    """Return an argparse type: an integer in ``[low, high]``."""
    accepted = f'accepted {low} to {high}'

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{shown(text)} is not an integer: {accepted}')
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: {accepted}')
        return value
    parse.__name__ = 'integer'
    return parse


def max_workers():
    """Return the most worker processes accepted: eight per CPU."""
    return 8 * (os.cpu_count() or 1)


def worker_count(text):
    """Argparse type: worker processes, 0 (one per CPU) to :func:`max_workers`."""
    accepted = f'accepted 0 (one per CPU) to {max_workers()} (8 per CPU)'
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{shown(text)} is not an integer: {accepted}')
    if not 0 <= value <= max_workers():
        raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: {accepted}')
    return value


def check_steps(dt, t_end, configurations=1, t_end_name='t_end'):
    """
    Refuse a step whose runs cannot finish (:data:`MAX_STEPS` per run, :data:`MAX_WORK` in all).

    :param t_end_name: how the tool's user sets ``t_end`` (an option, or the fixed ``t_end``).
    :raises ValueError: naming the step, the step count and what is accepted.
    """
    if dt > t_end:
        raise ValueError(f'--dt {dt:g} s is longer than {t_end_name} {t_end:g} s: accepted '
                         f'(0, {t_end:g}] s')
    steps = t_end / dt
    shown_steps = format_count(math.ceil(steps)) if math.isfinite(steps) else 'inf'
    if not steps <= MAX_STEPS:
        raise ValueError(f'--dt {dt:g} s makes {shown_steps} steps to {t_end_name} {t_end:g} s: '
                         f'accepted at most {format_count(MAX_STEPS)} steps per run (--dt >= '
                         f'{t_end / MAX_STEPS:.3g} s, or a shorter {t_end_name})')
    total = steps * configurations
    if total > MAX_WORK:
        raise ValueError(f'{format_count(configurations)} configurations x {shown_steps} steps '
                         f'({t_end_name} {t_end:g} s / --dt {dt:g} s) = '
                         f'{format_count(math.ceil(total))} steps: accepted at most '
                         f'{format_count(MAX_WORK)} (a coarser --dt, a shorter {t_end_name} or '
                         'fewer configurations)')


def inclusive_range(start, stop, step, limit):
    """
    Return ``start, start + step, ...`` up to ``stop``, rounded to 12 significant digits.

    ``stop`` is included when it falls on a step, to 1e-9 of a step.

    :param limit: the most values accepted.
    :raises ValueError: for a step <= 0, ``stop < start`` or more than ``limit`` values.
    """
    if not step > 0.0:
        raise ValueError(f'step {step:g} is out of range: accepted > 0')
    if stop < start:
        raise ValueError(f'stop {stop:g} is below start {start:g}: accepted start <= stop')
    span = (stop - start) / step
    size = math.floor(span + 1e-9) + 1 if span <= limit else None
    if size is None or size > limit:
        if size is None:
            size = math.floor(span) + 1 if math.isfinite(span) else math.inf
        shown_size = format_count(size) if math.isfinite(size) else 'inf'
        raise ValueError(f'{shown_size} values (step {step:g}): accepted at most '
                         f'{format_count(limit)}')
    values = [float(f'{start + k * step:.12g}') for k in range(size)]
    if len(set(values)) < len(values):
        raise ValueError(f'step {step:g} is below the 12 significant digits of the values: '
                         f'accepted >= {abs(stop) * 1e-11:.3g}')
    return values


def bounds(text, with_step=False):
    """
    Parse ``LOW:HIGH`` (or, ``with_step``, ``LOW:HIGH[:STEP]``) with 0 < LOW < HIGH.

    :returns: ``[low, high]`` or ``[low, high, step]``.
    :raises argparse.ArgumentTypeError: naming the text and the accepted form.
    """
    form = 'LOW:HIGH[:STEP]' if with_step else 'LOW:HIGH'
    counts = (2, 3) if with_step else (2,)
    try:
        values = [float(v) for v in text.split(':')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{shown(text)} is not {form} in numbers')
    if len(values) not in counts or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'{shown(text)} is not {form}')
    if not 0.0 < values[0] < values[1]:
        raise argparse.ArgumentTypeError(f'{shown(text)}: accepted 0 < LOW < HIGH')
    if len(values) == 3 and values[2] <= 0.0:
        raise argparse.ArgumentTypeError(f'{shown(text)}: step {values[2]:g} is out of range: '
                                         'accepted > 0')
    return values
