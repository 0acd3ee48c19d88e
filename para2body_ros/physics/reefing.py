"""
Staged reefing: a canopy that opens in N >= 1 stages, as data for the flight kernel.

Stage i (1-based) is the canopy held by its reefing line at a reefed size S_i, a ratio of the
full-open projected area (in this model the drag area is proportional to the projected area, D1,
so the projected-area and drag-area ratios are the same number). Disreef i (its line cut) opens
the canopy from S_i towards S_{i+1} (S_{N+1}: full open) by stage i's growth law over its
filling time; the included air (eq 12) follows the area. A disreef is triggered by the stage's
cutter, ``cut_delay`` s after release (in this model release is line stretch, D5), by a
``reefing_cut`` command (each command cuts the next stage), or by both, whichever comes first;
a cutter that has fired by the time its stage would open cuts that stage at once (a skipped
stage). doc/physics.md, "Staged reefing", has the model and its validation.

With no stages given a configuration has today's single stage: the reefed size from the reefing
line (D2), the report's filling time and eq 1, no cutter (cut by command: at release in the
report).
"""

from dataclasses import dataclass
import math
import numbers

from . import canopy
from .errors import InvalidConfigError
from .state import MAX_STAGES  # the kernel's parameter row holds this many

REPORT = 'report'
"""The growth law of eq 1 (the report's exponential, Berndt and DeWeese)."""

GROWTH_NAMES = {'solid_cloth': 2.0, 'ribbon': 1.0, 'extended_skirt': 0.5}
"""Knacke's exponents of the power law (t / t_f)^e by canopy type."""

LAW_REPORT = 0.0
"""The kernel's code of eq 1 (a power law is coded by its exponent, > 0)."""

MAX_EXPONENT = 10.0


def law_code(growth):
    """Return the kernel's code of a growth law: 0 for eq 1, else the power law's exponent."""
    if growth == REPORT:
        return LAW_REPORT
    if isinstance(growth, str):
        return GROWTH_NAMES[growth]
    return float(growth)


def _accepted_growth():
    names = ', '.join(f"'{n}' ({e:g})" for n, e in GROWTH_NAMES.items())
    return (f"'{REPORT}' (eq 1), {names} or an exponent in (0, {MAX_EXPONENT:g}] of "
            '(t / t_f)^e')


def _number(field, value, unit, accepted, check, allow_none=True):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(value) or not check(float(value)):
        raise InvalidConfigError(field, value, unit, accepted)
    return float(value)


@dataclass(frozen=True)
class ReefingStage:
    """
    One reefing stage: its reefed size, its opening (growth law, filling time) and its cutter.

    :param ratio: the reefed projected (= drag) area over the full-open one, in (0, 1]; ``None``
        (stage 1 only): the reefed size of the reefing line ``reefing_line_length`` (D2).
    :param fill_time: the filling time t_f of the opening this stage's disreef starts, s;
        for eq 1 its curve's t_f (the report's: the opening from a reefed size lasts less),
        for a power law the opening's duration. ``None`` with no ``fill_constant``: the
        configuration's ``filling_time``.
    :param fill_constant: Knacke's fill constant n instead: t_f = n D0 / v, v the parachute's
        air-relative speed at the disreef.
    :param growth: ``'report'`` (eq 1), a power-law exponent e of (t / t_f)^e, or one of
        ``'solid_cloth'`` (2), ``'ribbon'`` (1), ``'extended_skirt'`` (0.5).
    :param cut_delay: the cutter's delay from release (line stretch), s; ``None``: no cutter
        (the stage is cut by a ``reefing_cut`` command only).
    """

    ratio: float | None = None
    fill_time: float | None = None
    fill_constant: float | None = None
    growth: str | float = REPORT
    cut_delay: float | None = None

    def validate(self, where='reefing_stages[1]'):
        """Return a copy with numbers as floats; raise one line naming a bad value and range."""
        ratio = _number(f'{where}.ratio', self.ratio, '', 'in (0, 1] (area over full open)',
                        lambda v: 0.0 < v <= 1.0)
        fill_time = _number(f'{where}.fill_time', self.fill_time, 's', 'in (0, inf) s',
                            lambda v: v > 0.0)
        fill_constant = _number(f'{where}.fill_constant', self.fill_constant, '',
                                'in (0, inf) (t_f = n D0 / v)', lambda v: v > 0.0)
        if fill_time is not None and fill_constant is not None:
            raise InvalidConfigError(f'{where}.fill_constant', fill_constant, '',
                                     f'None when fill_time is given ({fill_time:g} s): one of '
                                     'the two')
        growth = self.growth
        if isinstance(growth, str):
            if growth != REPORT and growth not in GROWTH_NAMES:
                raise InvalidConfigError(f'{where}.growth', growth, '', _accepted_growth())
        else:
            growth = _number(f'{where}.growth', growth, '', _accepted_growth(),
                             lambda v: 0.0 < v <= MAX_EXPONENT, allow_none=False)
        cut_delay = _number(f'{where}.cut_delay', self.cut_delay, 's',
                            'in [0, inf) s after release, or None (cut by command)',
                            lambda v: v >= 0.0)
        return ReefingStage(ratio, fill_time, fill_constant, growth, cut_delay)

    @property
    def law(self):
        """Return the kernel's code of the growth law: 0 for eq 1, > 0 the exponent."""
        return law_code(self.growth)


def stages_from(value):
    """Return a tuple of :class:`ReefingStage` from stages, mappings or ``None``."""
    if value is None:
        return ()
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise InvalidConfigError('reefing_stages', value, '',
                                 'a sequence of ReefingStage (or mappings of its fields)')
    out = []
    for i, stage in enumerate(value, 1):
        if isinstance(stage, dict):
            unknown = sorted(set(stage) - set(ReefingStage.__dataclass_fields__))
            if unknown:
                raise InvalidConfigError(f'reefing_stages[{i}].{unknown[0]}',
                                         stage[unknown[0]], '', 'one of ' + ', '.join(
                                             ReefingStage.__dataclass_fields__))
            stage = ReefingStage(**stage)
        elif not isinstance(stage, ReefingStage):
            raise InvalidConfigError(f'reefing_stages[{i}]', stage, '',
                                     'a ReefingStage or a mapping of its fields')
        out.append(stage)
    return tuple(out)


def from_arrays(ratios=(), fill_times=(), cut_delays=(), fill_constants=(), growths=()):
    """
    Return the stages of parallel arrays (a node's or a command's parameters).

    Empty arrays: no stages (today's single stage). The arrays given must have one entry per
    stage; a ratio, fill time or fill constant <= 0 and a negative cut delay mean "not given"
    (a stage-1 ratio from the reefing line, the configuration's filling time, no cutter), and a
    growth <= 0 eq 1, since ROS array parameters hold no ``None``. :func:`to_arrays` is the
    inverse.
    """
    arrays = {'reefing_stage_ratios': list(ratios), 'reefing_stage_fill_times': list(fill_times),
              'reefing_stage_cut_delays': list(cut_delays),
              'reefing_stage_fill_constants': list(fill_constants),
              'reefing_stage_growths': list(growths)}
    lengths = {name: len(v) for name, v in arrays.items() if len(v)}
    if not lengths:
        return ()
    n = max(lengths.values())
    for name, length in lengths.items():
        if length != n:
            longest = max(lengths, key=lengths.get)
            raise InvalidConfigError(name, arrays[name], '',
                                     f'{n} entries, one per stage, as {longest} has (or empty)')
    if n > MAX_STAGES:
        longest = max(lengths, key=lengths.get)
        raise InvalidConfigError(longest, arrays[longest], '', f'at most {MAX_STAGES} stages')

    def pick(name, i, positive=True):
        values = arrays[name]
        if not values:
            return None
        value = values[i]
        if isinstance(value, numbers.Real) and not isinstance(value, bool) and (
                value <= 0.0 if positive else value < 0.0):
            return None
        return value

    stages = []
    for i in range(n):
        growth = arrays['reefing_stage_growths'][i] if arrays['reefing_stage_growths'] \
            else REPORT
        if isinstance(growth, str):
            try:
                growth = float(growth)
            except ValueError:
                pass
        if isinstance(growth, numbers.Real) and not isinstance(growth, bool) and growth <= 0.0:
            growth = REPORT  # 0 (or less): eq 1
        stages.append(ReefingStage(
            ratio=pick('reefing_stage_ratios', i), fill_time=pick('reefing_stage_fill_times', i),
            fill_constant=pick('reefing_stage_fill_constants', i), growth=growth,
            cut_delay=pick('reefing_stage_cut_delays', i, positive=False)))
    return tuple(stages)


ARRAY_NAMES = ('reefing_stage_ratios', 'reefing_stage_fill_times', 'reefing_stage_cut_delays',
               'reefing_stage_fill_constants', 'reefing_stage_growths')
"""The parallel arrays of :func:`from_arrays`, as ``sim_node`` and ``carp_release`` name them."""


def to_arrays(stages):
    """
    Return ``{array name: list of floats}`` of stages (:data:`ARRAY_NAMES`; all empty: none).

    The inverse of :func:`from_arrays`: ``None`` is 0 (-1 for a cut delay), eq 1 is 0; an
    array that says nothing (every entry "not given") is empty, so a node's parameters show
    only the arrays that were set (a single stage of the report's values: all empty, the same
    canopy).
    """
    if not stages:
        return {name: [] for name in ARRAY_NAMES}
    arrays = {
        'reefing_stage_ratios': [0.0 if s.ratio is None else float(s.ratio) for s in stages],
        'reefing_stage_fill_times': [0.0 if s.fill_time is None else float(s.fill_time)
                                     for s in stages],
        'reefing_stage_cut_delays': [-1.0 if s.cut_delay is None else float(s.cut_delay)
                                     for s in stages],
        'reefing_stage_fill_constants': [0.0 if s.fill_constant is None
                                         else float(s.fill_constant) for s in stages],
        'reefing_stage_growths': [float(law_code(s.growth)) for s in stages],
    }
    nothing = {'reefing_stage_cut_delays': -1.0}
    return {name: values if any(v != nothing.get(name, 0.0) for v in values) else []
            for name, values in arrays.items()}


def from_named_arrays(arrays):
    """Return the stages of ``{array name: values}`` (:data:`ARRAY_NAMES`; missing: empty)."""
    unknown = sorted(set(arrays) - set(ARRAY_NAMES))
    if unknown:
        raise InvalidConfigError(unknown[0], arrays[unknown[0]], '',
                                 'one of ' + ', '.join(ARRAY_NAMES))
    return from_arrays(*(arrays.get(name, ()) for name in (
        'reefing_stage_ratios', 'reefing_stage_fill_times', 'reefing_stage_cut_delays',
        'reefing_stage_fill_constants', 'reefing_stage_growths')))


@dataclass(frozen=True)
class Stage:
    """
    A stage as the kernel flies it (SI, no ``None``).

    ``area``: the reefed projected area S_i, m^2; ``fill_time``: t_f, s (NaN: from the fill
    constant); ``fill_constant``: n (NaN: none); ``law``: 0 eq 1, else the exponent;
    ``cut_delay``: the cutter's delay from release, s (inf: none).
    """

    area: float
    fill_time: float
    fill_constant: float
    law: float
    cut_delay: float


def resolve(config):
    """
    Return the configuration's stages as the kernel flies them, validated together.

    No stages: one, today's. Checks the sequence: the ratios (and the reefing line's size for
    a stage 1 without ratio) increase strictly towards full open; a power law of exponent < 1
    (an infinite dS/dt at the disreef) needs the paper's momentum form.
    """
    given = config.reefing_stages
    full = config.full_open_area
    line_area = math.pi * config.reefed_radius**2  # D2, as config.reef_time_unclamped has it
    if not given:
        return (Stage(line_area, config.filling_time, math.nan, LAW_REPORT, math.inf),)
    if len(given) > MAX_STAGES:
        raise InvalidConfigError('reefing_stages', len(given), 'stages',
                                 f'at most {MAX_STAGES} stages')
    stages = []
    previous = 0.0
    for i, stage in enumerate(given, 1):
        where = f'reefing_stages[{i}]'
        if stage.ratio is None and i > 1:
            raise InvalidConfigError(f'{where}.ratio', None, '',
                                     'in (0, 1]: only stage 1 may take its size from the '
                                     'reefing line (None)')
        area = line_area if stage.ratio is None else stage.ratio * full
        ratio = area / full
        if not area > previous:
            raise InvalidConfigError(
                f'{where}.ratio', stage.ratio if stage.ratio is not None else ratio, '',
                f"in ({previous / full:.6g}, 1]: the stages' sizes must increase to full open "
                '(1)')
        law = stage.law
        if 0.0 < law < 1.0 and config.momentum_form == 'conservative':
            raise InvalidConfigError(
                f'{where}.growth', stage.growth, '',
                "an exponent >= 1 or 'report' with momentum_form 'conservative' (an exponent "
                "below 1 has an infinite dS/dt at the disreef), or momentum_form 'paper'")
        fill_time = stage.fill_time
        if fill_time is None and stage.fill_constant is None:
            fill_time = config.filling_time
        stages.append(Stage(
            area, math.nan if fill_time is None else fill_time,
            math.nan if stage.fill_constant is None else stage.fill_constant, law,
            math.inf if stage.cut_delay is None else stage.cut_delay))
        previous = area
    return tuple(stages)


def reefed_area(config, stages):
    """
    Return the area the canopy holds from release to its first disreef, m^2.

    Stage 1's size as its opening's law has it at the cut: eq 1 with a filling time given is
    its curve at t_r (today's reefed area, clamped to the curve's start 0.0054 S0 where the
    reefing line is shorter, D2); a power law, or eq 1 whose filling time comes from a fill
    constant, holds S_1 (eq 1: not below its curve's start).
    """
    first = stages[0]
    s0 = config.nominal_area
    if first.law == LAW_REPORT:
        if not config.reefing_stages:
            area, _ = canopy.projected_area(-1.0, s0, config.filling_time, config.reef_time)
            return area
        if math.isfinite(first.fill_time):
            target = stages[1].area if len(stages) > 1 else config.full_open_area
            tau, duration = canopy.fill_span(LAW_REPORT, first.area, target,
                                             config.full_open_area, s0, first.fill_time)
            area, _ = canopy.eq1_area(-1.0, s0, first.fill_time, tau, duration)
            return area
        return max(first.area, s0 * (canopy.AREA_LAW_OFFSET + canopy.AREA_LAW_GAIN))
    return first.area
