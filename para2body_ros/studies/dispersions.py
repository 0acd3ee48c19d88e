"""
Dispersions of a Monte Carlo run: what may be dispersed, how it is written, how it is drawn.

A dispersion names a field (an SI configuration field such as ``filling_time``, a flight or wind
field such as ``wind_east``, ``release_delay_s`` or ``reefing_cut_delay_s``) and a distribution:
``normal:SIGMA`` (about the nominal value), ``uniform:LOW:HIGH`` or
``triangular:LOW:MODE:HIGH`` (the field's values).
A number ending in ``%`` is relative to the nominal value: ``normal:10%`` has a sigma of 10 % of
the nominal's magnitude, ``uniform:-5%:5%`` spans the nominal -5 % to +5 % (of its magnitude).
Draws are truncated to the field's accepted range (a normal draw outside it is drawn again; a
uniform or triangular range outside it is refused). doc/studies.md, "What may be dispersed";
doc/physics.md, "Monte Carlo: dispersions and statistics".

Every drop draws from its own generator, seeded by the master seed, the drop's index and the
field's name (:func:`generator`), so drop i gets the same value of a field however the drops are
split into chunks or workers, and whichever other fields are dispersed with it (common random
numbers across runs that differ in their other dispersions).
"""

from dataclasses import dataclass
import math
import re
import zlib

import numpy as np

from . import scans as scanning
from .. import cli, user_files
from ..errors import Para2BodyError
from ..physics import FIELDS
from ..physics.config import FieldSpec

KINDS = {'normal': 1, 'uniform': 2, 'triangular': 3}
"""Each distribution and how many numbers it takes."""

MIN_ACCEPTANCE = 1e-3
"""The smallest probability a truncated normal may keep inside the field's range."""

MAX_REDRAWS = 100_000
"""Draws of a truncated normal before giving up (at MIN_ACCEPTANCE, never reached in practice)."""

RELEASE_DELAY = 'release_delay_s'
CUT_DELAY = 'reefing_cut_delay_s'
TURBULENCE_OFFSET = 'turbulence_offset_s'
EXIT_INTERVAL = 'exit_interval_s'

WIND_FIELDS = {spec.name: spec for spec in (
    FieldSpec('wind_speed_scale', '', 'wind_speed_scale', 'factor on the speed of the whole '
              'mean wind (constant, boundary layer and profile)', 0.0, 10.0, True, True),
    FieldSpec('wind_direction_offset_deg', 'deg', 'wind_direction_offset_deg',
              'turn of the whole mean wind, degrees clockwise (its direction from grows)',
              -180.0, 180.0, True, True),
    FieldSpec(RELEASE_DELAY, 's', RELEASE_DELAY, 'release later than planned by this many s '
              '(the aircraft flies on: an along-track position error)', -60.0, 60.0, True,
              True),
    FieldSpec(CUT_DELAY, 's', CUT_DELAY, 'cut the reefing line this many s after release '
              '(rounded to whole steps; 0: at release, as the report)', 0.0, 60.0, True, True),
    FieldSpec(EXIT_INTERVAL, 's', EXIT_INTERVAL, "a stick's exit intervals (--bundles K > 1): "
              'each of the K - 1 draws its own (exit_interval_I_s)', 0.0, 600.0, True, True),
)}
"""Fields of the Monte Carlo run beside the configuration's and the flight's."""

LAYER_FIELDS = {
    'wind_speed_scale_': FieldSpec('wind_speed_scale_K', '', 'wind_speed_scale_K',
                                   "factor on the speed of the wind profile's row K", 0.0, 10.0,
                                   True, True),
    'wind_direction_offset_deg_': FieldSpec(
        'wind_direction_offset_deg_K', 'deg', 'wind_direction_offset_deg_K',
        "turn of the wind profile's row K, degrees clockwise", -180.0, 180.0, True, True),
}
"""Per-layer fields: the prefix, then the profile row number K (1 = the file's first row)."""

STAGE_FIELDS = {
    'reefing_stage_ratio_': FieldSpec(
        'reefing_stage_ratio_K', '', 'reefing_stage_ratio_K',
        "reefing stage K's reefed area over the full-open area", 0.0, 1.0, False, True),
    'reefing_stage_fill_time_': FieldSpec(
        'reefing_stage_fill_time_K', 's', 'reefing_stage_fill_time_K',
        "reefing stage K's filling time", 0.0, math.inf, False, False),
    'reefing_stage_fill_constant_': FieldSpec(
        'reefing_stage_fill_constant_K', '', 'reefing_stage_fill_constant_K',
        "reefing stage K's fill constant n (t_f = n D0 / v)", 0.0, math.inf, False, False),
    'reefing_stage_cut_delay_': FieldSpec(
        'reefing_stage_cut_delay_K', 's', 'reefing_stage_cut_delay_K',
        "reefing stage K's cutter delay from release", 0.0, 1.0e6, True, True),
}
"""Per-stage fields: the prefix, then the reefing stage number K (1 = the first stage)."""

STAGE_ATTRIBUTES = {'reefing_stage_ratio_': 'ratio', 'reefing_stage_fill_time_': 'fill_time',
                    'reefing_stage_fill_constant_': 'fill_constant',
                    'reefing_stage_cut_delay_': 'cut_delay'}
"""The :class:`~..physics.reefing.ReefingStage` field each per-stage prefix disperses."""


def interval_name(i):
    """Return the drawn name of a stick's exit interval ``i`` (1: bundle 1 to bundle 2)."""
    return f'exit_interval_{i}_s'


def stage_field(name):
    """Return ``(prefix, stage K)`` of a per-stage field name, or ``None``."""
    for prefix in STAGE_FIELDS:
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            return prefix, int(name[len(prefix):])
    return None


NOMINAL = {'wind_speed_scale': 1.0, 'wind_direction_offset_deg': 0.0, RELEASE_DELAY: 0.0,
           CUT_DELAY: 0.0}

_EXCLUDED = {'equilibrium_speed', 'turbulence_seed'}


class DispersionError(Para2BodyError, ValueError):
    """A dispersion is not acceptable; the message is one line naming the value."""


@dataclass(frozen=True)
class Dispersion:
    """
    One dispersed field.

    :ivar name: the field's name.
    :ivar kind: ``'normal'``, ``'uniform'`` or ``'triangular'``.
    :ivar numbers: the distribution's numbers as written (sigma; low, high; low, mode, high).
    :ivar relative: which of ``numbers`` are relative to the nominal value (fractions).
    :ivar spec: the field's :class:`~.physics.config.FieldSpec` (its accepted range).
    """

    name: str
    kind: str
    numbers: tuple
    relative: tuple
    spec: FieldSpec

    @property
    def layer(self):
        """Return the profile row (1-based) of a per-layer field, or ``None``."""
        match = re.fullmatch(r'.*_(\d+)', self.name)
        return int(match.group(1)) if match and self.spec.name.endswith('_K') else None

    def resolved(self, nominal):
        """Return the distribution's numbers in the field's units for a nominal value."""
        scale = abs(nominal)
        return tuple(scale * v if rel and self.kind == 'normal' else
                     nominal + scale * v if rel else v
                     for v, rel in zip(self.numbers, self.relative))

    def check(self, nominal):
        """
        Refuse a distribution that cannot give values in the field's range about ``nominal``.

        :raises DispersionError: naming the field, the numbers and the accepted range.
        """
        spec = self.spec
        values = self.resolved(nominal)
        shown = f'{self.name}={self.text()}'
        if self.kind == 'normal':
            sigma = values[0]
            if not sigma >= 0.0:
                raise DispersionError(f'{shown}: sigma {sigma:g} is out of range: accepted >= 0')
            if not spec.contains(nominal):
                raise DispersionError(f'{shown}: the nominal {self.name} = {nominal:g} is out '
                                      f'of range: accepted {spec.accepted()}')
            if sigma > 0.0 and _acceptance(nominal, sigma, spec) < MIN_ACCEPTANCE:
                raise DispersionError(
                    f'{shown}: sigma {sigma:g} about {nominal:g} keeps less than '
                    f'{MIN_ACCEPTANCE:g} of the draws in the accepted range {spec.accepted()}')
            return
        if self.kind == 'uniform':
            low, high = values
            if not low <= high:
                raise DispersionError(f'{shown}: low {low:g} is above high {high:g}: accepted '
                                      'LOW <= HIGH')
        else:
            low, mode, high = values
            if not low <= mode <= high or low == high:
                raise DispersionError(f'{shown}: accepted LOW <= MODE <= HIGH with LOW < HIGH '
                                      f'(got {low:g}, {mode:g}, {high:g})')
        for value in (low, high):
            if not spec.contains(value):
                raise DispersionError(f'{shown}: {value:g} {spec.unit} is outside the '
                                      f'accepted range of {self.name}, {spec.accepted()}'
                                      .replace('  ', ' '))

    def draw(self, rng, nominal):
        """Return one value drawn with ``rng`` about ``nominal`` (truncated to the range)."""
        values = self.resolved(nominal)
        if self.kind == 'uniform':
            return float(rng.uniform(values[0], values[1]))
        if self.kind == 'triangular':
            return float(rng.triangular(*values))
        sigma = values[0]
        if sigma == 0.0:
            return float(nominal)
        for _ in range(MAX_REDRAWS):
            value = float(nominal + sigma * rng.standard_normal())
            if self.spec.contains(value):
                return value
        raise DispersionError(f'{self.name}: no draw inside {self.spec.accepted()} after '
                              f'{MAX_REDRAWS} tries')

    def text(self):
        """Return the distribution as written on the command line."""
        def one(v, rel):
            return f'{100.0 * v:g}%' if rel else f'{v:g}'
        return ':'.join([self.kind] + [one(v, r) for v, r in zip(self.numbers, self.relative)])


def _acceptance(mean, sigma, spec):
    """Return P(low < X < high) for X ~ N(mean, sigma^2)."""
    def cdf(x):
        if x == math.inf:
            return 1.0
        if x == -math.inf:
            return 0.0
        return 0.5 * (1.0 + math.erf((x - mean) / (sigma * math.sqrt(2.0))))
    return cdf(spec.high) - cdf(spec.low)


def field_spec(name, profile_rows=0, stages=0):
    """
    Return the :class:`FieldSpec` of a dispersable name.

    :param profile_rows: the rows of the wind profile (for the per-layer names).
    :param stages: the canopy's reefing stages (for the per-stage names).
    :raises DispersionError: for an unknown name, listing what is accepted.
    """
    staged = stage_field(name)
    if staged is not None:
        prefix, stage = staged
        if not 1 <= stage <= stages:
            raise DispersionError(f'{name}: stage {stage} is out of range: accepted 1 to '
                                  f'{stages} (the reefing stages of the configuration)')
        return STAGE_FIELDS[prefix]
    if name in FIELDS and name not in _EXCLUDED:
        return FIELDS[name]
    if name in scanning.FLIGHT_FIELDS and name not in _EXCLUDED:
        return scanning.FLIGHT_FIELDS[name]
    if name in WIND_FIELDS:
        return WIND_FIELDS[name]
    for prefix, spec in LAYER_FIELDS.items():
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            row = int(name[len(prefix):])
            if not profile_rows:
                raise DispersionError(f'{name} disperses row {row} of the wind profile, which '
                                      'needs --wind-profile')
            if not 1 <= row <= profile_rows:
                raise DispersionError(f'{name}: row {row} is out of range: accepted 1 to '
                                      f'{profile_rows} (the rows of --wind-profile)')
            return spec
    fields = [n for n in FIELDS if n not in _EXCLUDED]
    flight = [n for n in scanning.FLIGHT_FIELDS if n not in _EXCLUDED]
    raise DispersionError(
        f'unknown field {cli.shown(name)}: accepted the configuration fields '
        f'({", ".join(fields)}), the flight fields ({", ".join(flight)}), '
        f'{", ".join(WIND_FIELDS)}, wind_speed_scale_K, wind_direction_offset_deg_K (K: a '
        'row of --wind-profile) or reefing_stage_ratio_K, reefing_stage_fill_time_K, '
        'reefing_stage_fill_constant_K, reefing_stage_cut_delay_K (K: a reefing stage)')


def _number(text, what):
    text = text.strip()
    relative = text.endswith('%')
    body = text[:-1] if relative else text
    try:
        value = cli.number(body, what)
    except ValueError as error:
        raise DispersionError(str(error)) from None
    return (value / 100.0 if relative else value), relative


def parse(text, profile_rows=0, stages=0):
    """
    Parse ``NAME=normal:SIGMA``, ``NAME=uniform:LOW:HIGH`` or ``NAME=triangular:LOW:MODE:HIGH``.

    :raises DispersionError: naming the bad part and what is accepted.
    """
    name, sep, spec = text.partition('=')
    name = name.strip()
    if not sep or not name:
        raise DispersionError(f'{cli.shown(text)} is not NAME=DISTRIBUTION (e.g. '
                              'filling_time=normal:0.5 or wind_east=uniform:-3:3)')
    return from_text(name, spec, profile_rows, stages)


def from_text(name, spec, profile_rows=0, stages=0):
    """Return the :class:`Dispersion` of ``name`` with the distribution text ``spec``."""
    field = field_spec(name, profile_rows, stages)
    parts = spec.strip().split(':')
    kind = parts[0].strip()
    if kind not in KINDS:
        raise DispersionError(f'{name}: distribution {cli.shown(kind)} is unknown: accepted '
                              'normal:SIGMA, uniform:LOW:HIGH or triangular:LOW:MODE:HIGH')
    count = KINDS[kind]
    if len(parts) - 1 != count:
        form = {'normal': 'normal:SIGMA', 'uniform': 'uniform:LOW:HIGH',
                'triangular': 'triangular:LOW:MODE:HIGH'}[kind]
        raise DispersionError(f'{name}={cli.brief(spec)}: accepted {form} ({count} '
                              f'number{"s" if count > 1 else ""})')
    what = {'normal': ('sigma',), 'uniform': ('low', 'high'),
            'triangular': ('low', 'mode', 'high')}[kind]
    numbers = [_number(p, f'{name} {w}') for p, w in zip(parts[1:], what)]
    if kind == 'normal' and numbers[0][0] < 0.0:
        raise DispersionError(f'{name}={cli.brief(spec)}: sigma {numbers[0][0]:g} is out of '
                              'range: accepted >= 0')
    return Dispersion(name, kind, tuple(v for v, _ in numbers), tuple(r for _, r in numbers),
                      field)


_PARAMETERS = {'normal': ('sigma',), 'uniform': ('low', 'high'),
               'triangular': ('low', 'mode', 'high')}


def load(path, profile_rows=0, stages=0):
    """
    Read a YAML dispersion file: a mapping of field names to distributions.

    Each value is the text of the command line (``filling_time: normal:0.5``) or a mapping
    (``{distribution: normal, sigma: 0.5}``, ``{distribution: uniform, low: -3, high: 3}``,
    ``{distribution: triangular, low: 4, mode: 5, high: 7}``; numbers may be ``'10%'``). The
    mapping may sit under a top-level ``dispersions`` key. Read by
    :func:`para2body_ros.user_files.load_yaml` (a regular file within its limits).

    :raises DispersionError: naming the file and the entry.
    """
    where = repr(str(path))
    try:
        data = user_files.load_yaml(path)
    except user_files.UserFileError as error:
        place = f', {error.where}' if error.where else ''
        raise DispersionError(f'{where}{place}: {error.problem}') from None
    if isinstance(data, dict) and set(data) == {'dispersions'}:
        data = data['dispersions']
    if not isinstance(data, dict) or not data:
        raise DispersionError(f'{where} holds no mapping of field names to distributions')
    out = []
    for name, value in data.items():
        try:
            field_spec(name, profile_rows, stages)  # a known name: short, safe to show
        except DispersionError as error:
            raise DispersionError(f'{where}: {error}') from None
        if isinstance(value, str):
            text = value
        elif isinstance(value, dict):
            text = _mapping_text(where, name, value)
        else:
            raise DispersionError(f'{where}: {name}: {user_files.shown(value)} is not a '
                                  'distribution: accepted text such as normal:0.5 or a mapping')
        try:
            out.append(from_text(name, text, profile_rows, stages))
        except DispersionError as error:
            raise DispersionError(f'{where}: {error}') from None
    return out


def _mapping_text(where, name, value):
    """Return the command-line text of a distribution written as a mapping."""
    kind = value.get('distribution')
    keys = _PARAMETERS.get(kind) if isinstance(kind, str) else None
    if keys is None:
        shown = cli.shown(kind) if isinstance(kind, str) else user_files.shown(kind)
        raise DispersionError(f'{where}: {name}: distribution {shown} is unknown: accepted '
                              'normal, uniform or triangular')
    extra = sorted(set(value) - set(keys) - {'distribution'})
    missing = [k for k in keys if k not in value]
    if extra or missing:
        raise DispersionError(f'{where}: {name}: a {kind} distribution takes '
                              f'{", ".join(keys)} (got {user_files.brief(", ".join(value))})')
    parts = [kind]
    for key in keys:
        number = value[key]
        if isinstance(number, bool) or not isinstance(number, (int, float, str)):
            raise DispersionError(f'{where}: {name}: {key} = {user_files.shown(number)} is not '
                                  "a number: accepted a number, or a percentage such as '10%'")
        if isinstance(number, int) and not isinstance(number, bool):
            try:
                number = float(number)
            except OverflowError:
                raise DispersionError(f'{where}: {name}: {key} = {user_files.shown(number)} is '
                                      'out of range: accepted a finite number') from None
        parts.append(str(number))
    return ':'.join(parts)


def generator(seed, drop, name):
    """
    Return drop ``drop``'s generator of field ``name`` under the master ``seed``.

    ``SeedSequence(seed, spawn_key=(drop, crc32(name)))``: the drop's child of the master seed
    (as ``SeedSequence(seed).spawn`` numbers its children), and within it one stream per field.
    """
    key = (int(drop), zlib.crc32(name.encode('utf-8')))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))
