"""
The flight engine: one drop and M drops on the flight kernel (:mod:`.kernel`).

:func:`parameters` turns a configuration and its scene (heading, start, ground, atmosphere)
into the kernel's parameter row (:data:`.state.PARAMETERS`); :func:`wind_data` turns the drops'
wind models into the kernel's wind data. :class:`Flight` is one drop stepped by its owner (the
single-drop API of :mod:`.simulator` and :mod:`.spatial`, which ``sim_node`` steps in sim time
and commands at run time); :func:`fly` flies M drops to their ends in one call of the kernel
and returns their figures as arrays (:class:`Flights`). Every drop's numbers depend only on its
own inputs, so any grouping or split of the drops gives the same numbers bit for bit.
"""

from dataclasses import dataclass
import math
import time

import numpy as np

from . import kernel
from . import state as layout
from .wind import hints_for, WindData

_P = layout.PARAMETERS
_R = layout.RECORD
N = layout.STATE_SIZE

HISTORY_HORIZON_S = 600.0
"""A single drop's gust history is generated this far ahead of the time stepped to, s."""


def air_direction(heading, flight_path_angle):
    """
    Return the unit vector (east, north, up) of a flight path in ``map``.

    ``heading`` is the ENU yaw (0 east, pi/2 north), ``flight_path_angle`` Phi_0 positive
    below the horizontal (the report's convention).
    """
    horizontal = math.cos(flight_path_angle)
    return (horizontal * math.cos(heading), horizontal * math.sin(heading),
            -math.sin(flight_path_angle))


AIRCRAFT_TRACKS = ('ground', 'air')
"""The run-ins the aircraft flies (``aircraft_track``): 'ground' holds its ground track along the
heading by crabbing into the mean wind at its altitude; 'air' flies its airspeed along the
heading and drifts with the wind (the model's original flight)."""


def check_track(track):
    """Return ``track`` if it is one of :data:`AIRCRAFT_TRACKS`, else raise (one line)."""
    if track not in AIRCRAFT_TRACKS:
        raise ValueError(f'aircraft_track = {track!r} is not a run-in: accepted '
                         + ' or '.join(repr(t) for t in AIRCRAFT_TRACKS))
    return track


def crab(config, wind_east, wind_north, heading, altitude=None):
    """
    Return the aircraft's horizontal air velocity (east, north) holding its ground track.

    The air velocity a_h of magnitude V_a cos(Phi_0) for which a_h + w lies along the heading
    h, in the horizontal wind w (m/s): a_h = sqrt(|a_h|^2 - (w.n)^2) h - (w.n) n, n left of h.

    :raises ValueError: (one line) if the crosswind w.n is at least |a_h|, or the ground speed
        along h would not be positive.
    """
    level = config.aircraft_speed * math.cos(config.flight_path_angle)
    cos, sin = math.cos(heading), math.sin(heading)
    cross = wind_north * cos - wind_east * sin + 0.0
    head = 0.0 - (wind_east * cos + wind_north * sin)
    if abs(cross) >= level or math.sqrt(max(level * level - cross * cross, 0.0)) <= head:
        where = '' if altitude is None else f' at {altitude:.6g} m'
        raise ValueError(
            f"aircraft_track = 'ground' cannot be flown in the mean wind ({wind_east:.6g}, "
            f'{wind_north:.6g}) m/s{where}, heading {heading:.6g} rad: crosswind {cross:.6g} '
            f'm/s, headwind {head:.6g} m/s: accepted |crosswind| < the horizontal airspeed '
            f'{level:.6g} m/s and headwind < sqrt(airspeed^2 - crosswind^2) (or '
            "aircraft_track 'air')")
    along = math.sqrt(level * level - cross * cross)
    return (along * cos + cross * sin, along * sin - cross * cos)


def check_flyable(config, wind, heading, altitude, track):
    """Raise ValueError (one line) if ``track`` cannot be flown in ``wind``'s mean there."""
    if check_track(track) == 'ground' and wind is not None:
        east, north, _ = wind.mean_velocity(altitude)
        crab(config, east, north, heading, altitude)


def air_heading(config, wind, heading, altitude, track):
    """
    Return the ENU yaw of the aircraft's air velocity (its nose) at ``altitude``, rad.

    ``heading`` itself for 'air', and for 'ground' without a crosswind in the mean wind there;
    else the yaw of the crab (:func:`crab`), into the wind.
    """
    if check_track(track) == 'air' or wind is None:
        return heading
    east, north, _ = wind.mean_velocity(altitude)
    if north * math.cos(heading) - east * math.sin(heading) == 0.0:
        return heading
    a = crab(config, east, north, heading, altitude)
    return math.atan2(a[1], a[0])


def default_divergence_speed(config):
    """Return the speed no body reaches in a sane run: 20 times the larger of V_a and V_e, m/s."""
    return 20.0 * max(config.aircraft_speed, config.equilibrium_test_speed)


def parameters(config, *, heading=0.0, start=(0.0, 0.0, 0.0), ground_z=-math.inf,
               atmosphere=None, divergence_speed=None, track='air', start_t=0.0):
    """
    Return the kernel's parameter row of one drop (:data:`.state.PARAMETERS`), float64.

    :param config: an :class:`~.config.AirdropConfig` (its density is the reference one).
    :param heading: the ENU yaw of the aircraft's air velocity, rad.
    :param start: the aircraft's (x, y, z) in ``map`` when a drop is released (:func:`fly`).
    :param ground_z: the ground plane's z (-inf: no ground).
    :param atmosphere: ``None`` (the configuration's density) or a standard atmosphere
        (``kernel_kind`` and ``elevation_m``).
    :param divergence_speed: the speed that fails a step, m/s (default
        :func:`default_divergence_speed`).
    :param track: the aircraft's run-in, one of :data:`AIRCRAFT_TRACKS` (the release's air
        velocity; with 'ground' the aircraft crabs into the mean wind).
    :param start_t: when :func:`fly` releases the drop, s (0; a bundle's exit in a stick).
    """
    c = config
    limit = divergence_speed or default_divergence_speed(c)
    e = air_direction(heading, c.flight_path_angle)
    values = {
        'line_stiffness': c.line_stiffness, 'line_length': c.line_length,
        'cargo_mass': c.cargo_mass, 'cargo_drag': 0.5 * c.air_density * c.cargo_drag_area,
        'cargo_drag_area': c.cargo_drag_area, 'gravity': c.gravity,
        'canopy_weight': c.canopy_mass * c.gravity, 'half_rho': 0.5 * c.air_density,
        'canopy_mass': c.canopy_mass, 'air_density': c.air_density,
        'nominal_area': c.nominal_area, 'filling_time': c.filling_time,
        'reef_time': c.reef_time, 'opening': c.opening_duration,
        'nominal_radius': c.nominal_radius, 'suspension_line_length': c.suspension_line_length,
        'crown_ratio': c.crown_ratio, 'added_mass_factor': c.added_mass_factor,
        'canopy_drag_coefficient': c.canopy_drag_coefficient,
        'conservative': float(c.momentum_form == 'conservative'),
        'equilibrium_speed': c.equilibrium_speed_factor * c.equilibrium_test_speed,
        'equilibrium_band': c.equilibrium_band, 'tan_band': math.tan(c.equilibrium_band),
        'limit2': limit * limit, 'ground_z': ground_z,
        'cos_heading': math.cos(heading), 'sin_heading': math.sin(heading),
        'aircraft_speed': c.aircraft_speed,
        'release_speed_air': c.aircraft_speed - c.release_speed,
        'direction_x': e[0], 'direction_y': e[1], 'direction_z': e[2],
        'start_x': start[0], 'start_y': start[1], 'start_z': start[2], 'start_t': start_t,
        'ground_track': float(check_track(track) == 'ground'),
        'atmosphere': float(getattr(atmosphere, 'kernel_kind', layout.ATMOSPHERE_CONSTANT)),
        'elevation': getattr(atmosphere, 'elevation_m', 0.0),
    }
    row = np.zeros(layout.PARAMETER_SIZE)  # still air: WindData.add fills the wind's slots
    row[_P['profile']] = -1.0
    for name, value in values.items():
        row[_P[name]] = value
    stages = c.stages
    row[_P['stages']] = len(stages)
    for name, field in (('stage_area', 'area'), ('stage_fill_time', 'fill_time'),
                        ('stage_fill_constant', 'fill_constant'), ('stage_law', 'law'),
                        ('stage_cutter', 'cut_delay')):
        row[_P[name]:_P[name] + layout.MAX_STAGES] = math.nan
        row[_P[name]:_P[name] + len(stages)] = [getattr(stage, field) for stage in stages]
    row[_P['reefed_area']] = c.reefed_area
    row[_P['full_area']] = c.full_open_area
    return row


def release_cut_step(config):
    """
    Return the step of the ``reefing_cut`` command of a drop cut as the report cuts it.

    0 (with the release, the report's t = 0) for a canopy whose first stage has no cutter;
    -1 (no command: the cutters disreef it) for one whose first stage has one.
    """
    return 0 if not math.isfinite(config.stages[0].cut_delay) else -1


def check_atmosphere(atmosphere):
    """Return ``atmosphere`` if the kernel flies it (``None`` or a standard one), else raise."""
    if atmosphere is not None and getattr(atmosphere, 'kernel_kind', None) is None:
        raise TypeError(f'atmosphere {atmosphere!r} is not one the kernel flies: accepted None '
                        "(the configuration's density), ConstantDensity or StandardAtmosphere "
                        '(para2body_ros.physics.atmosphere)')
    return atmosphere


def check_wind(wind):
    """Return ``wind`` if the kernel flies it (``None`` or a model of .wind), else raise."""
    if wind is not None and not callable(getattr(wind, 'terms', None)):
        raise TypeError(f'wind {wind!r} is not one the kernel flies: accepted the models of '
                        'para2body_ros.physics.wind (and their sums), or None for still air')
    return wind


class Flight:
    """
    One drop on the kernel: its parameters, its record, its wind data; stepped by its owner.

    :param row: the drop's :func:`parameters`.
    :param wind: its wind model (``None``: still air).
    :param t: the sim time from which the wind is flown, s.
    """

    def __init__(self, row, wind=None, t=0.0):
        self.P = row
        self.R = np.zeros(layout.RECORD_SIZE)
        self.R[_R['cut']] = self.R[_R['open_at']] = math.nan
        self.W = np.zeros((layout.WORK_ROWS, N))
        self.set_wind(wind, t)

    def set_wind(self, wind, t):
        """Fly in ``wind`` from ``t`` on; the gust histories cover a horizon beyond ``t``."""
        self.wind = check_wind(wind)
        self._until = t + HISTORY_HORIZON_S if wind is not None and not wind.steady \
            else math.inf
        data = WindData()
        data.add(wind, self.P, 0.0 if self._until == math.inf else self._until)
        self.data = data.arrays()
        self.hints = hints_for(self.P)

    def cover(self, t):
        """Make sure the wind data reaches time ``t`` (a longer gust history if needed)."""
        if t > self._until - 1.0:
            self.set_wind(self.wind, max(t, 2.0 * self._until - HISTORY_HORIZON_S))

    @property
    def y(self):
        """Return the state, a view of the record (:data:`.state.STATE_NAMES`)."""
        return self.R[0:N]

    def release(self, t, position):
        """Release the drop at ``t`` from the aircraft at ``position`` (D5)."""
        self.cover(t)
        kernel.release_drop(self.P, self.R, *self.data, self.hints, float(t), *map(
            float, position))

    def cut(self, t):
        """
        Cut the next stage's reefing line at ``t`` (a ``reefing_cut`` command; :meth:`log`).

        :returns: the stages cut (0: none was left; more than 1: later stages whose cutters had
            fired, skipped).
        """
        self.cover(t)
        return int(kernel.cut_drop(self.P, self.R, *self.data, self.hints, float(t)))

    @property
    def stages_cut(self):
        """Return how many stages have been disreefed."""
        return int(self.R[_R['stage']])

    def fills(self):
        """
        Return the openings started so far, in order: one dict each.

        Keys: ``start`` (its cut, s), ``law`` (0: eq 1, else the exponent), ``filling_time``,
        ``tau`` (eq 1's time at the start), ``duration``, ``from_area`` and ``to_area``
        (m^2), ``target`` (the stage it opens to; N + 1: full open).
        """
        R = self.R
        names = (('start', 'fill_start'), ('law', 'fill_law'), ('filling_time', 'fill_time'),
                 ('tau', 'fill_tau'), ('duration', 'fill_duration'), ('from_area', 'fill_from'),
                 ('to_area', 'fill_to'), ('target', 'fill_target'))
        return [{key: float(R[_R[field] + f]) for key, field in names}
                for f in range(int(R[_R['fills']]))]

    def advance(self, t_base, n0, dt, count, record=None):
        """
        Step ``count`` times from step ``n0`` of the time base ``t_base`` (stops at an event).

        :returns: the steps done; fewer than ``count`` after an event, or a failed step (then
            :attr:`failure` is set).
        """
        self.cover(t_base + (n0 + count + 1) * dt)
        if record is None:
            record = _NO_RECORD
        return kernel.advance(self.P, self.R, self.W, *self.data, self.hints, float(t_base),
                              int(n0), float(dt), int(count), record)

    def log(self):
        """Return the last step's events: ``[(kind, t, state)]`` (:data:`.state.EVENT_*`)."""
        R = self.R
        out = []
        for k in range(int(R[_R['log_count']])):
            at = _R['log_y'] + k * N
            out.append((int(R[_R['log_kind'] + k]), float(R[_R['log_t'] + k]),
                        R[at:at + N].tolist()))
        return out

    def log_stages(self):
        """Return the stage of each event of :meth:`log` (0: an event of no stage)."""
        R = self.R
        return [int(R[_R['log_stage'] + k]) for k in range(int(R[_R['log_count']]))]

    @property
    def failure(self):
        """Return ``(t, reason, state)`` of a failed step, or ``None``."""
        R = self.R
        if not R[_R['failed']]:
            return None
        reason = layout.FAIL_REASONS[int(R[_R['fail_reason']])].format(
            limit=math.sqrt(self.P[_P['limit2']]))
        return (float(R[_R['fail_t']]), reason,
                R[_R['fail_y']:_R['fail_y'] + N].tolist())

    def clear_failure(self):
        """Forget a failed step (the state is the last good one)."""
        self.R[_R['failed']] = 0.0

    def tension(self):
        """Return the line tension now, N."""
        return float(kernel.tension(self.P, self.R))

    def tensions(self, states):
        """
        Return the line tension of each row of ``states`` (the kernel's layout), N.

        :func:`.kernel.tension`'s operations in its order, elementwise: the same bits.
        """
        P = self.P
        dx = states[:, 6] - states[:, 0]
        dy = states[:, 7] - states[:, 1]
        dz = states[:, 8] - states[:, 2]
        stretch = np.sqrt(dx * dx + dy * dy + dz * dz) - P[kernel.P_L]
        return P[kernel.P_K] * 0.5 * (stretch + np.abs(stretch))


_NO_RECORD = np.zeros((0, N))


def wind_data(winds, rows, until):
    """
    Write the winds of M drops into their parameter rows; return the kernel's wind data.

    :param winds: one wind model (or ``None``) for all, a sequence of one per drop, a
        :class:`~.wind_ensemble.WindEnsemble` of M members (member i for drop i), or a pair
        ``(ensemble, members)`` (member ``members[i]`` for drop i).
    :param rows: the drops' parameter rows, shape (M, PARAMETER_SIZE), written in place.
    :param until: the latest sim time a drop flies to, s (gust histories cover it).
    :returns: ``(kinds, starts, values)``.
    """
    data = WindData()
    if isinstance(winds, tuple) and len(winds) == 2 and hasattr(winds[0], 'fill'):
        winds[0].fill(data, rows, winds[1], until)  # (ensemble, members)
    elif hasattr(winds, 'fill'):
        winds.fill(data, rows, np.arange(len(winds)), until)
    elif not isinstance(winds, (list, tuple)):
        check_wind(winds)
        data.add(winds, rows[0], until)
        rows[1:, _WIND] = rows[0, _WIND]
    else:
        seen = {}
        for row, model in zip(rows, winds):
            key = id(model)
            if key in seen:  # drops that share a model object share its data
                row[_WIND] = seen[key][_WIND]
            else:
                data.add(check_wind(model), row, until)
                seen[key] = row
    return data.arrays()


_WIND = slice(_P['windy'], _P['wind_count'] + 1)
"""The wind's fields of a parameter row (:data:`.state.PARAMETERS`)."""


@dataclass
class Flights:
    """
    The figures of M drops flown by :func:`fly`, one row per drop (SI, ``map``).

    ``out`` holds :data:`.state.RESULT`, ``counts`` :data:`.state.COUNTS` and ``states``
    :data:`.state.STATES` (each a full state). Fields a drop did not reach are NaN.
    """

    out: np.ndarray
    counts: np.ndarray
    states: np.ndarray
    rows: np.ndarray

    def __getattr__(self, name):
        """Return a figure (``peak_tension``) or a state (``landing_state``) of every drop."""
        if name in layout.RESULT_SPANS:  # per stage: shape (M, MAX_STAGES [+ 1])
            o = layout.RESULT[name]
            return self.out[:, o:o + layout.RESULT_SPANS[name]]
        if name in layout.RESULT:
            return self.out[:, layout.RESULT[name]]
        if name in layout.COUNTS:
            return self.counts[:, layout.COUNTS[name]]
        if name.endswith('_state') and name[:-6] in layout.STATES:
            return self.states[:, layout.STATES[name[:-6]]]
        raise AttributeError(name)

    def failure(self, i):
        """Return drop ``i``'s failure ``(t, reason, state)``, or ``None``."""
        if self.counts[i, layout.COUNTS['status']] != layout.STATUS_FAILED:
            return None
        reason = layout.FAIL_REASONS[int(self.counts[i, layout.COUNTS['fail_reason']])]
        limit = math.sqrt(self.rows[i, _P['limit2']])
        return (float(self.fail_t[i]), reason.format(limit=limit),
                self.states[i, layout.STATES['fail']].tolist())


def fly(rows, cut_steps, winds, dt, n_steps, *, stop_on_equilibrium=False, t_min=None,
        probe_step=-1):
    """
    Fly M drops from release to their ends (:func:`.kernel.fly`); return their figures.

    Each drop is released at its row's ``start_t`` (0 unless it is a later bundle of a stick,
    :mod:`.stick`), and its times (events, ``t_final``) are sim times from there on.

    :param rows: the drops' :func:`parameters`, shape (M, PARAMETER_SIZE).
    :param cut_steps: each drop's reefing cut, in whole steps after release, shape (M,).
    :param winds: as :func:`wind_data`.
    :param dt: the step, s; ``n_steps`` the most steps a drop takes.
    :param stop_on_equilibrium: end a drop at equilibrium (once t >= ``t_min``).
    :param probe_step: keep each drop's state after this many steps (-1: none).
    :returns: a :class:`Flights`.
    """
    rows = np.array(rows, dtype=float, ndmin=2)
    m = rows.shape[0]
    latest = float(rows[:, _P['start_t']].max()) if m else 0.0
    kinds, starts, values = wind_data(winds, rows, latest + n_steps * dt)
    out = np.empty((m, layout.RESULT_SIZE))
    counts = np.empty((m, layout.COUNTS_SIZE), dtype=np.int64)
    states = np.empty((m, layout.STATES_SIZE, N))
    kernel.fly(rows, np.asarray(cut_steps, dtype=np.int64).reshape(m), kinds, starts, values,
               float(dt), int(n_steps), bool(stop_on_equilibrium),
               -math.inf if t_min is None else float(t_min), int(probe_step), out, counts,
               states)
    return Flights(out, counts, states, rows)


def exercise(config):
    """Run every entry point of the kernel once on tiny inputs (compiles or loads them)."""
    from .wind import ConstantWind, DrydenTurbulence, ProfileWind
    wind = (ProfileWind([(0.0, 1.0, 2.0), (100.0, 3.0, 4.0)]) + ConstantWind(1.0, 0.0)
            + DrydenTurbulence('light', 0))
    row = parameters(config, start=(0.0, 0.0, 100.0), ground_z=0.0)
    fly(row[None, :], [0], wind, 0.05, 3, probe_step=1)
    flight = Flight(row.copy(), wind)
    flight.release(0.0, (0.0, 0.0, 100.0))
    flight.cut(0.0)
    flight.advance(0.0, 0, 0.05, 2, np.zeros((2, N)))
    kernel.aircraft_path(row, *flight.data, flight.hints, 0.0, np.zeros(3), 0, 2, 0.01, 0.025)
    kernel.classify_history(np.zeros(3), 0.1)


def warm_up():
    """
    Compile (or load from numba's cache) every entry point of the kernel; say which it was.

    ``make install`` calls this (:func:`main`), so that a node or a study never waits for the
    compiler.

    :returns: ``{'warm': whether everything came from the cache, 'seconds': the time taken,
        'cache': where numba keeps the cache}``.
    """
    from . import table1
    start = time.perf_counter()
    exercise(table1.case(1))
    from .wind import turbulence
    dispatchers = (kernel.advance, kernel.release_drop, kernel.cut_drop, kernel.fly,
                   kernel.aircraft_path, kernel.classify_history, *turbulence.COMPILED)
    misses = sum(sum(d.stats.cache_misses.values()) for d in dispatchers)
    cache = next((d.stats.cache_path for d in dispatchers if d.stats.cache_path), None)
    return {'warm': misses == 0, 'seconds': time.perf_counter() - start, 'cache': cache}


def cold_start_note():
    """
    Warm the kernel up (:func:`warm_up`); return a one-line note if it had to compile.

    For a node's log at start: ``None`` when everything came from numba's cache (the usual
    case after ``make install``), else how long the compile took and where its cache is kept.
    """
    info = warm_up()
    if info['warm']:
        return None
    where = info['cache'] or 'nowhere (no writable cache directory: compiled in each process)'
    return (f"flight kernel compiled in {info['seconds']:.1f} s: numba's cache was cold "
            f'(kept in {where}; later starts load it)')


def main():
    """Warm the kernel up and say how (``make install`` runs this)."""
    info = warm_up()
    how = 'loaded from' if info['warm'] else 'compiled into'
    print(f"flight kernel {how} numba's cache in {info['seconds']:.1f} s ({info['cache']})")
