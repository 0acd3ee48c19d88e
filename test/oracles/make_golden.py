"""
Write the golden results of the engines of 78c5ff8 under ``test/data/golden/``.

The figures the flight kernel must keep (issue "One flight kernel"): every Table I case
(altitude loss, time to equilibrium, peak tension, the state at 5 s and at equilibrium) on the
planar single-case core and the planar batch at two steps; landing points, times of fall, peak
tensions and equilibria of spatial drops in still air, a constant wind, a sheared profile, a
power-law and a log-law boundary layer, Dryden turbulence (seeded), discrete gusts and the
standard atmosphere, on the spatial single-case core and the spatial batch; drops driven by
commands at run time (carried, released, cut, a new wind); ``sweep --to-ground`` drops, a CARP
and ``montecarlo`` runs (the bench_montecarlo scene, with and without turbulence: every drop's
drawn inputs and results).

Every float is written by ``json`` as its ``repr``, which reads back to the same float.

Run it against the engines it records, once, from a checkout of 78c5ff8 with the package
installed (``make install``), from the repository root::

    .venv/bin/python test/oracles/make_golden.py test/data/golden

It wrote the files with the engines that the flight kernel replaced; ``test/test_golden.py``
computes the same figures with this module on today's package and checks them against what it
wrote. Where the studies' API has changed since (a drop's scene is a
:class:`~para2body_ros.physics.scenario.Scenario` since h-structure), its calls follow today's
API for the same scenes: run on 78c5ff8 it needs the calls of that tree (``git show
72c21e3:test/oracles/make_golden.py``).
"""

import json
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
from para2body_ros.physics import (
    atmosphere,
    batch,
    EventKind,
    Simulator,
    spatial_batch,
    SpatialSimulator,
    table1,
    wind,
)
from para2body_ros.physics.carp import compute_carp
from para2body_ros.physics.scenario import Scenario, WindSettings
from para2body_ros.physics.summary import summarize
from para2body_ros.studies import dispersions as disp
from para2body_ros.studies import drops, scans
from para2body_ros.studies import montecarlo as mc

TABLE_STEPS = (2e-3, 1e-2)
"""The report tests' step and a coarser one (the batch engines' usual)."""

SPATIAL_STEPS = (1e-2, 5e-3)
"""montecarlo's and carp's default steps."""

SPATIAL_CASES = (
    # (case, momentum form, heading rad, release altitude m, aircraft start (x, y) m)
    (1, 'paper', 0.3, 457.2, (0.0, 0.0)),
    (1, 'conservative', -2.0, 600.0, (150.0, -40.0)),
    (26, 'paper', 1.0, 700.0, (0.0, 0.0)),
    (41, 'paper', 2.5, 457.2, (-30.0, 80.0)),
    (44, 'paper', 0.0, 457.2, (0.0, 0.0)),
)

PROFILE_ROWS = ((0.0, 2.0, 1.0), (60.0, 4.5, -0.5), (150.0, 6.0, -2.0), (400.0, 10.0, -6.0),
                (800.0, 13.0, -4.0))


def scenes():
    """Return ``{name: (wind model or None, atmosphere or None)}`` of the spatial scenes."""
    profile = wind.ProfileWind(PROFILE_ROWS)
    return {
        'still': (None, None),
        'constant': (wind.ConstantWind(6.0, -3.0, 0.4), None),
        'profile': (profile, None),
        'power_law': (wind.BoundaryLayerWind(7.0, 2.0, 10.0, exponent=0.2), None),
        'log_law': (wind.BoundaryLayerWind(-5.0, 4.0, 10.0, roughness_length_m=0.05,
                                           ceiling_m=300.0), None),
        'turbulence': (wind.build_wind(4.0, 2.0, turbulence='moderate', turbulence_seed=7),
                       None),
        'turbulence_profile': (profile + wind.DrydenTurbulence('severe', seed=11,
                                                               axis_yaw_rad=0.4), None),
        'gust_ramp': (wind.ConstantWind(3.0, 0.0)
                      + wind.DiscreteGust(0.0, 5.0, 1.0, start_s=8.0, rise_s=2.0), None),
        'gust_pulse': (wind.DiscreteGust(-4.0, 2.0, -1.5, start_s=3.0, rise_s=1.5,
                                         shape='pulse'), None),
        'atmosphere': (profile, atmosphere.StandardAtmosphere(1200.0)),
        'atmosphere_uniform': (None, atmosphere.ConstantDensity(1.0)),
    }


def plain(value):
    """Return ``value`` with numpy scalars and arrays as Python floats, ints and lists."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if hasattr(value, 'value') and hasattr(value, 'name'):  # an enum
        return value.value
    return value


def write(directory, name, data):
    """Write ``data`` to ``directory/name.json``."""
    path = Path(directory) / f'{name}.json'
    path.write_text(json.dumps(plain(data), indent=1, allow_nan=True) + '\n', encoding='utf-8')
    print(f'wrote {path}', file=sys.stderr)


def events_of(events):
    """Return the events as ``[{kind, t, state, tension}]``."""
    return [{'kind': e.kind.value, 't': e.t, 'state': list(e.sample.state),
             'tension': e.sample.tension} for e in events]


# Table I, planar.

def planar_single(number, dt, momentum_form='paper'):
    """Return one case's figures on the planar single-case core."""
    trajectory = Simulator(table1.case(number, momentum_form=momentum_form)).run(
        dt, t_end=300.0)
    summary = summarize(trajectory)
    i = trajectory.index(5.0)
    return {
        'summary': summary.__dict__,
        'state_5s': {'t': trajectory.t[i], 'state': trajectory.y[:, i]},
        'events': events_of(trajectory.events),
        'steps': len(trajectory.t) - 1,
    }


def planar_batch(numbers, dt, momentum_form='paper', t_min=None):
    """Return the planar batch's figures of the cases ``numbers``."""
    configs = [table1.case(n, momentum_form=momentum_form) for n in numbers]
    result = batch.run(configs, dt, t_end=300.0, t_min=t_min, probe_time=5.0)
    return {name: getattr(result, name) for name in (
        'status', 't_eq', 'state_eq', 't_final', 'state_final', 'steps', 'peak_tension',
        'peak_tension_time', 'theta_max', 'approach', 'initial_tension', 'probe_state',
        'probe_t')}


def table_golden():
    """Return the Table I golden data."""
    out = {'cases': list(table1.CASES), 'single': {}, 'batch': {}}
    for dt in TABLE_STEPS:
        out['single'][repr(dt)] = {n: planar_single(n, dt) for n in table1.CASES}
        out['batch'][repr(dt)] = planar_batch(table1.CASES, dt)
    out['single_conservative'] = {n: planar_single(n, 1e-2, 'conservative')
                                  for n in table1.CASES}
    out['batch_conservative'] = planar_batch(table1.CASES, 1e-2, 'conservative')
    out['batch_t_min'] = {'cases': [1, 8, 26, 44], 't_min': 45.0,
                          'result': planar_batch([1, 8, 26, 44], 1e-2, t_min=45.0)}
    return out


# Spatial drops.

def spatial_single(case, dt, wind_model, atmosphere_model, cut_delay=0.0):
    """Return one drop's figures on the spatial single-case core, to the ground."""
    number, form, heading, altitude, start = case
    sim = SpatialSimulator(table1.case(number, momentum_form=form), heading=heading,
                           release_altitude=altitude, aircraft_start=start,
                           target=(40.0, -25.0), wind=wind_model, atmosphere=atmosphere_model,
                           released=False)
    sim.release()
    cut_steps = round(cut_delay / dt)
    peak, peak_t, steps = sim.tension, sim.t, 0
    best = None
    while sim.touchdown is None and steps < 100_000:
        if steps == cut_steps:
            sim.reefing_cut()
        sim.step(dt)
        steps += 1
        if sim.tension > peak:
            peak, peak_t = sim.tension, sim.t
        if best is None or abs(sim.t - 5.0) < best[0]:
            best = (abs(sim.t - 5.0), sim.t, list(sim.state))
    touchdown = sim.touchdown
    return {
        'touchdown': touchdown.__dict__, 'peak_tension': peak, 'peak_tension_time': peak_t,
        'events': events_of(sim.events), 'state_5s': {'t': best[1], 'state': best[2]},
        'steps': steps,
    }


def spatial_batch_run(dt, wind_model, atmosphere_model, cut_delay=0.0):
    """Return the spatial batch's figures of every case of :data:`SPATIAL_CASES` in one run."""
    configs = [table1.case(n, momentum_form=f) for n, f, _, _, _ in SPATIAL_CASES]
    result = spatial_batch.run(
        configs, dt, headings=[c[2] for c in SPATIAL_CASES],
        release_altitudes=[c[3] for c in SPATIAL_CASES],
        aircraft_starts=[c[4] for c in SPATIAL_CASES], targets=(40.0, -25.0),
        winds=wind_model, atmospheres=atmosphere_model, cut_delays=cut_delay)
    return {name: getattr(result, name) for name in (
        'status', 'landing_time', 'landing_state', 't_eq', 'state_eq', 't_final',
        'state_final', 'steps', 'peak_tension', 'peak_tension_time', 'theta_max', 'approach',
        'initial_tension', 'miss_distance')}


def spatial_golden():
    """Return the spatial golden data: every scene, case and step on both engines."""
    out = {'cases': SPATIAL_CASES, 'profile_rows': PROFILE_ROWS, 'scenes': {}}
    for name, (wind_model, atmosphere_model) in scenes().items():
        scene = {'single': {}, 'batch': {}}
        for dt in SPATIAL_STEPS:
            scene['single'][repr(dt)] = [spatial_single(c, dt, wind_model, atmosphere_model)
                                         for c in SPATIAL_CASES]
            scene['batch'][repr(dt)] = spatial_batch_run(dt, wind_model, atmosphere_model)
        out['scenes'][name] = scene
    # A reefing cut 2 s after release (a whole number of steps), in the profile.
    profile = wind.ProfileWind(PROFILE_ROWS)
    out['cut_delay'] = {
        'delay': 2.0, 'dt': 1e-2,
        'single': [spatial_single(c, 1e-2, profile, None, 2.0) for c in SPATIAL_CASES],
        'batch': spatial_batch_run(1e-2, profile, None, 2.0),
    }
    return out


# Commands at run time.

def commanded_spatial():
    """Return a spatial drop carried, released, cut and given a new wind at run time."""
    gusty = wind.ProfileWind(PROFILE_ROWS) + wind.DrydenTurbulence('light', seed=5)
    sim = SpatialSimulator(table1.case(1), heading=0.8, release_altitude=500.0,
                           aircraft_start=(-200.0, 30.0), wind=gusty, released=False, t0=3.0)
    log = []
    for _ in range(150):
        sim.step(1e-2)
    log.append(('aircraft', sim.t, list(sim.aircraft_state()[0]) + list(sim.aircraft_state()[1])))
    sim.release()
    for _ in range(120):
        sim.step(1e-2)
    sim.reefing_cut()
    for _ in range(900):
        sim.step(1e-2)
    log.append(('state', sim.t, list(sim.state)))
    sim.set_wind(wind.ConstantWind(-2.0, 5.0))
    for _ in range(4):
        sim.step(4e-3)  # a new dt starts a new time base
    while sim.touchdown is None:
        sim.step(1e-2)
    return {'log': log, 'events': events_of(sim.events), 'touchdown': sim.touchdown.__dict__,
            't': sim.t, 'state': list(sim.state)}


def commanded_planar():
    """Return a planar run carried, released and cut at run time, to a ground."""
    sim = Simulator(table1.case(3), released=False, initial_altitude=300.0, t0=1.0)
    for _ in range(50):
        sim.step(2e-3)
    sim.release()
    for _ in range(100):
        sim.step(2e-3)
    sim.reefing_cut()
    trajectory = sim.run(2e-3, t_end=200.0, stop_on=(EventKind.GROUND,))
    return {'events': events_of(sim.events), 't': sim.t, 'state': list(sim.state),
            'final_recorded': list(trajectory.y[:, -1]), 'samples': len(trajectory.t)}


def aircraft_path():
    """Return an aircraft's path in a profile with turbulence, climbing (integrated)."""
    air = wind.ProfileWind(PROFILE_ROWS) + wind.DrydenTurbulence('moderate', seed=3)
    sim = SpatialSimulator(table1.case(24), heading=1.2, release_altitude=457.2,
                           aircraft_start=(5.0, 6.0), wind=air, released=False)
    return [[t] + list(sim.aircraft_state(t)[0]) + list(sim.aircraft_state(t)[1])
            for t in (0.0, 0.013, 1.0, 3.0, 12.345, 30.0)]


# Studies.

def to_ground_golden():
    """Return ``sweep --to-ground`` drops on the single-case core and the batch engine."""
    flights = []
    for k in range(8):
        flight = dict(scans.FLIGHT_DEFAULTS)
        flight.update(heading=0.4 * k, wind_east=-3.0 + k, wind_north=2.0 - 0.5 * k,
                      wind_shear_exponent=(0.0, 0.14, 0.3)[k % 3], turbulence_seed=k % 2)
        flights.append(flight)
    # aircraft_track 'air': 78c5ff8's aircraft, which drifts (the scene's default is 'ground').
    scene = Scenario(release_altitude=457.2, target=(30.0, 10.0),
                     aircraft_track='air').with_wind(turbulence='light')
    plan = drops.DropPlan(dt=1e-2, scenario=scene)
    jobs = [(table1.case((1, 26, 44)[k % 3]), f) for k, f in enumerate(flights)]
    return {
        'flights': flights,
        'single': [_drop_fields(drops.fly(c, f, plan)) for c, f in jobs],
        'batch': [_drop_fields(r) for r in drops.fly_batch(jobs, plan)],
    }


def _drop_fields(result):
    """Return a DropResult's fields; a staged canopy's (empty for these drops) are later."""
    return {k: v for k, v in result.__dict__.items()
            if not (k in ('stage_peak_tension', 'stage_cut_time') and v == ())}


def carp_golden():
    """Return a CARP in a gusty profile with a cut delay."""
    gusty = wind.ProfileWind(PROFILE_ROWS) + wind.DrydenTurbulence('light', seed=2)
    plan = compute_carp(table1.case(1), gusty, altitude=457.2, heading=0.4,
                        target=(100.0, 50.0), aircraft=(-3000.0, 0.0), cut_delay=1.5)
    return {'point': plan.point, 'drop': plan.drop.__dict__,
            'still_air': plan.still_air.__dict__, 'release_time': plan.release_time,
            'landing': plan.landing}


def montecarlo_plan(n, turbulence):
    """Return bench_montecarlo's plan (17-row veering profile, five dispersions), n drops."""
    rows = []
    for k in range(17):
        altitude = 50.0 * k
        speed = 3.0 + 9.0 * math.sqrt(altitude / 800.0)
        toward = math.radians(30.0 + 4.0 * k)
        rows.append((altitude, speed * math.cos(toward), speed * math.sin(toward)))
    texts = ('filling_time=normal:10%', 'wind_east=normal:1.5', 'wind_north=normal:1.5',
             'wind_speed_scale=normal:10%', 'release_delay_s=normal:0.5')
    config = table1.case(1)
    scene = Scenario(release_altitude=457.2, target=(50.0, 20.0),
                     wind=WindSettings(turbulence=turbulence), aircraft_track='air')
    plan = mc.Plan(config=config, dispersions=tuple(disp.parse(t, len(rows)) for t in texts),
                   n=n, seed=1, dt=1e-2, t_end=mc.drops.fall_bound(config, 457.2),
                   scenario=scene, profile_rows=rows)
    mc.check(plan)
    return plan


def montecarlo_golden(n, turbulence):
    """Return every drop of a montecarlo run: its drawn inputs and results."""
    plan = montecarlo_plan(n, turbulence)
    chunks = list(mc.run_local(plan, mc.chunk_bounds(n, 100), 1))

    def cat(name):
        return np.concatenate([getattr(c, name) for c in chunks])
    return {
        'n': n, 'turbulence': turbulence,
        'inputs': [x for c in chunks for x in c.inputs],
        'errors': [e for c in chunks for e in c.errors],
        'approach': [a for c in chunks for a in c.approach],
        **{name: cat(name) for name in (
            'status', 'east', 'north', 'time_of_fall', 'landing_speed', 'peak_tension',
            'peak_tension_time', 'altitude_loss', 'equilibrium_time', 'theta_max',
            'initial_tension')},
    }


def main():
    """Write every golden file into the directory given (default test/data/golden)."""
    directory = Path(sys.argv[1] if len(sys.argv) > 1 else 'test/data/golden')
    directory.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(['git', 'rev-parse', 'HEAD'], capture_output=True, text=True,
                            check=False).stdout.strip()
    write(directory, 'source', {'commit': commit, 'numpy': np.__version__})
    write(directory, 'table1', table_golden())
    write(directory, 'spatial', spatial_golden())
    write(directory, 'commands', {'spatial': commanded_spatial(), 'planar': commanded_planar(),
                                  'aircraft': aircraft_path()})
    write(directory, 'studies', {'to_ground': to_ground_golden(), 'carp': carp_golden()})
    write(directory, 'montecarlo', {'still_turbulence': montecarlo_golden(300, 'none'),
                                    'light_turbulence': montecarlo_golden(100, 'light')})


if __name__ == '__main__':
    main()
