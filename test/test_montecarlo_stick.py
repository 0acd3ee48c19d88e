"""``montecarlo --bundles K``: a stick per drop, bit-identical on any split, the in-zone share."""

import json
import math

import numpy as np
from para2body_ros.physics import stick, table1, wind
from para2body_ros.physics.scenario import Scenario, WindSettings
from para2body_ros.studies import dispersions as disp
from para2body_ros.studies import montecarlo as mc
import pytest

# A stick in turbulence, with every kind of dispersion a stick adds to a drop's.
DISPERSIONS = ('exit_interval_s=normal:0.3', 'wind_north=uniform:-2:2',
               'release_delay_s=normal:0.5', 'filling_time=normal:10%',
               'reefing_cut_delay_s=uniform:0:1.5')
ZONE = (500 * 0.9144, 400 * 0.9144)  # 500 x 400 yd


def _plan(n=16, dispersions=DISPERSIONS, intervals=(1.0, 1.5, 1.0), turbulence='light',
          zone=ZONE, **scene):
    scene = Scenario(release_altitude=150.0, target=(300.0, 0.0),
                     wind=WindSettings(east=3.0, turbulence=turbulence, turbulence_seed=0),
                     **scene)
    plan = mc.Plan(config=table1.case(1), dispersions=tuple(disp.parse(t) for t in dispersions),
                   n=n, seed=7, dt=0.05, t_end=200.0, scenario=scene, exit_intervals=intervals,
                   drop_zone_size=zone)
    mc.check(plan)
    return plan


def _records(chunks, plan):
    return [json.dumps(obj) for chunk in chunks for obj in chunk.records(plan)]


def test_every_chunking_and_worker_count_gives_the_same_sticks_bit_for_bit():
    plan = _plan()
    one = _records(mc.run_local(plan, mc.chunk_bounds(plan.n, plan.n)), plan)
    assert _records(mc.run_local(plan, mc.chunk_bounds(plan.n, 3)), plan) == one
    assert _records(mc.run_local(plan, mc.chunk_bounds(plan.n, 5), workers=2), plan) == one
    drops = [json.loads(r) for r in one]
    assert [d['status'] for d in drops] == ['landed'] * plan.n
    # Each interval draws its own value; the bundles land in order along the track.
    assert len({d['exit_interval_1_s'] for d in drops}) == plan.n
    assert drops[0]['exit_interval_1_s'] != drops[0]['exit_interval_2_s']
    for d in drops:
        east = [d[f'bundle_{b}_landing_east_m'] for b in range(1, 5)]
        assert east == sorted(east)
        assert d['landing_east_m'] == d['bundle_1_landing_east_m']
        assert d['stick_length_m'] > 0.0 and d['stick_in_zone'] in (True, False)


def test_dask_gives_the_local_sticks(dask_cluster):
    plan = _plan()
    one = _records(mc.run_local(plan, mc.chunk_bounds(plan.n, plan.n)), plan)
    assert _records(mc.run_dask(plan, mc.chunk_bounds(plan.n, 7), dask_cluster.client),
                    plan) == one


@pytest.mark.parametrize('track', ['ground', 'air'])
def test_each_bundle_is_the_physics_sticks_bundle(track):
    """No dispersion, a constant crosswind: drop 0's bundles are stick.run's on its track."""
    plan = _plan(n=1, dispersions=(), turbulence='none', heading=0.4, aircraft_track=track)
    chunk = mc.run_chunk(plan, 0, 1)
    flown = stick.run(table1.case(1), plan.dt, exit_intervals=plan.exit_intervals,
                      heading=0.4, release_altitude=150.0, wind=wind.ConstantWind(3.0, 0.0),
                      target=(300.0, 0.0), cut_delays=0.0, t_end=200.0, aircraft_track=track)
    points = flown.landing_points
    assert np.allclose(chunk.bundle_east[0], points[0], rtol=0.0, atol=1e-9)
    assert np.allclose(chunk.bundle_north[0], points[1], rtol=0.0, atol=1e-9)
    length, width, _, _ = flown.footprint
    assert chunk.stick_length[0] == pytest.approx(length, abs=1e-9)
    assert chunk.stick_width[0] == pytest.approx(width, abs=1e-9)
    track_vector = mc.flight.nominal_track(plan)
    assert track_vector == pytest.approx(flown.track, abs=1e-12)
    if track == 'ground':  # the zone's length axis is the heading, and so the stick's track
        assert track_vector == pytest.approx((math.cos(0.4), math.sin(0.4)), abs=1e-12)
    assert chunk.in_zone[0] == float(stick.in_zone(points, track_vector, (300.0, 0.0), *ZONE))
    # The other track is another stick (the 3 m/s east wind has a crosswind of 1.2 m/s).
    other = stick.run(table1.case(1), plan.dt, exit_intervals=plan.exit_intervals,
                      heading=0.4, release_altitude=150.0, wind=wind.ConstantWind(3.0, 0.0),
                      target=(300.0, 0.0), cut_delays=0.0, t_end=200.0,
                      aircraft_track='air' if track == 'ground' else 'ground')
    assert not np.allclose(chunk.bundle_east[0], other.landing_points[0], rtol=0.0, atol=0.1)


def test_a_drawn_wind_a_ground_track_stick_cannot_crab_into_fails_that_drop_alone():
    dispersions = ('wind_north=uniform:0:100',)
    for track in ('ground', 'air'):
        plan = _plan(n=12, dispersions=dispersions, turbulence='none', zone=None,
                     aircraft_track=track)
        chunk = mc.run_chunk(plan, 0, plan.n)
        north = [x['wind_north'] for x in chunk.inputs]
        for k, value in enumerate(north):
            error = chunk.errors[k]
            if track == 'ground' and value >= table1.case(1).aircraft_speed:
                assert error is not None and "aircraft_track = 'ground' cannot be flown" in error
                assert '\n' not in error and 'crosswind' in error
                assert math.isnan(chunk.stick_length[k])
            else:
                assert error is None and chunk.status[k] == 0, (track, value, error)
                assert math.isfinite(chunk.stick_length[k])
        assert any(w >= 67.056 for w in north) and any(w < 67.056 for w in north)


def test_the_summary_counts_the_sticks_all_in_the_zone():
    plan = _plan(n=30, zone=(400.0, 50.0))
    chunks = list(mc.run_local(plan, mc.chunk_bounds(plan.n, 11)))
    acc = mc.Accumulator(plan.stage_count, plan.bundles, plan.drop_zone_size)
    try:
        for chunk in chunks:
            acc.add(chunk)
        summary = mc.summary_of(acc, plan.target, acc.counts)
    finally:
        acc.close()
    inside = np.concatenate([c.in_zone for c in chunks])
    s = summary['stick']
    assert s['bundles'] == 4 and s['in_zone'] == int(inside.sum())
    assert 0 < s['in_zone'] < plan.n  # the zone is tight enough to miss some
    assert s['in_zone_probability'] == s['in_zone'] / plan.n
    lengths = np.concatenate([c.stick_length for c in chunks])
    assert s['stick_length_m']['p50'] == float(np.percentile(lengths, 50.0))
    assert s['stick_length_m']['max'] == float(lengths.max())
    text = mc.format_summary(summary)
    assert any(line.startswith('all 4 bundles in the 400 x 50 m drop zone:') for line in text)


def _outputs(run_main, tmp_path, name, *args):
    out = tmp_path / name
    out.mkdir()
    run_main(['montecarlo', '--n', '6', '--release-altitude', '150', '--dt', '0.05',
              '--target-x', '300', '--wind-east', '2', '--disperse', 'wind_north=normal:1',
              '--progress', 'off', '--json', str(out / 'drops.jsonl'), '--csv',
              str(out / 'drops.csv'), '--summary', str(out / 'summary.json'), *args]).check()
    return {p.name: p.read_bytes() for p in out.iterdir()}


def test_one_bundle_is_todays_run_byte_for_byte(run_main, tmp_path):
    today = _outputs(run_main, tmp_path, 'today')
    assert _outputs(run_main, tmp_path, 'one', '--bundles', '1', '--exit-interval', '2') == today
    stick_run = _outputs(run_main, tmp_path, 'stick', '--bundles', '3', '--drop-zone-length',
                         '457.2', '--drop-zone-width', '365.76', '--geojson',
                         str(tmp_path / 'zone.geojson'))
    features = json.loads((tmp_path / 'zone.geojson').read_text())['features']
    (zone,) = [f for f in features if f['properties']['kind'] == 'drop_zone']
    ring = zone['geometry']['coordinates'][0]
    assert len(ring) == 5 and ring[0] == ring[-1]
    assert zone['properties']['length_m'] == 457.2
    header = stick_run['drops.csv'].decode().splitlines()[0].split(',')
    assert header[-6:] == ['bundle_3_landing_east_m', 'bundle_3_landing_north_m',
                           'bundle_3_time_of_fall_s', 'stick_length_m', 'stick_width_m',
                           'stick_in_zone']
    # Every bundle's impact point, each naming its drop and bundle: the rows' landings.
    rows = [json.loads(line) for line in stick_run['drops.jsonl'].decode().splitlines()]
    impacts = {(f['properties']['drop'], f['properties']['bundle']):
               (f['properties']['east_m'], f['properties']['north_m'])
               for f in features if f['properties']['kind'] == 'impact'}
    want = {(row['drop'], b): (row[f'bundle_{b}_landing_east_m'],
                               row[f'bundle_{b}_landing_north_m'])
            for row in rows if row['status'] == 'landed' for b in (1, 2, 3)}
    assert len(want) == 18 and impacts == want
    summary = json.loads(stick_run['summary.json'])
    assert summary['stick']['drop_zone_length_m'] == 457.2
    assert summary['stick']['drop_zone_track'] == pytest.approx([1.0, 0.0])  # east, 2 m/s tail
    assert 'stick' not in json.loads(today['summary.json'])


@pytest.mark.parametrize('track', [None, 'ground', 'air'])
def test_each_drop_of_a_stick_flies_the_aircraft_track(run_main, tmp_path, track):
    """
    ``montecarlo --bundles 3`` in a crosswind on ``--aircraft-track`` (default ground).

    Every drop's stick is the physics core's on that track (its drawn wind), and the drop
    zone lies along the heading on a ground track, along the drifting track on an air one.
    """
    chosen = () if track is None else ('--aircraft-track', track)
    out = _outputs(run_main, tmp_path, 'run', '--bundles', '3', '--exit-interval', '1.5',
                   '--wind-north', '6', '--drop-zone-length', '457.2', '--drop-zone-width',
                   '365.76', *chosen)
    track = track or 'ground'
    summary = json.loads(out['summary.json'])
    config = table1.case(1)
    if track == 'ground':
        expected = (1.0, 0.0)
    else:
        speed = math.hypot(config.aircraft_speed + 2.0, 6.0)
        expected = ((config.aircraft_speed + 2.0) / speed, 6.0 / speed)
    assert summary['stick']['drop_zone_track'] == pytest.approx(expected, abs=1e-12)
    drops = [json.loads(line) for line in out['drops.jsonl'].decode().splitlines()]
    assert [d['status'] for d in drops] == ['landed'] * 6
    for d in drops:
        model = wind.ConstantWind(2.0, d['wind_north'])
        flown = stick.run(config, 0.05, exit_intervals=(1.5, 1.5), release_altitude=150.0,
                          wind=model, target=(300.0, 0.0), cut_delays=0.0,
                          aircraft_track=track)
        landings = [(d[f'bundle_{b}_landing_east_m'], d[f'bundle_{b}_landing_north_m'])
                    for b in (1, 2, 3)]
        assert np.allclose(np.array(landings).T, flown.landing_points, rtol=0.0, atol=1e-9)
        assert d['stick_width_m'] == pytest.approx(flown.footprint[1], abs=1e-9)
        if track == 'ground':  # a constant wind, on the track: the bundles in a line east
            assert abs(d['stick_width_m']) < 1e-9


@pytest.mark.parametrize('args, words', [
    (('--bundles', '3', '--drop-zone-length', '400'), '--drop-zone-length and '
                                                      '--drop-zone-width go together'),
    (('--bundles', '3', '--drop-zone-length', '400', '--drop-zone-width', '300'),
     'the drop zone is centred on the target'),
    (('--target-x', '1', '--drop-zone-length', '400', '--drop-zone-width', '300'),
     'the in-zone probability is of a stick: give --bundles K > 1'),
    (('--disperse', 'exit_interval_s=normal:0.1'), 'exit_interval_s disperses the exit '
                                                   'intervals of a stick, which needs --bundles'),
    (('--bundles', '3', '--exit-interval', '1,-2'), "argument --exit-interval: '-2' is out of "
                                                    'range: accepted [0, 600] s'),
    (('--bundles', '3', '--drop-zone-width', '-5', '--drop-zone-length', '1'),
     "argument --drop-zone-width: '-5' is out of range: accepted (0, 100000] m"),
])
def test_bad_stick_options_are_one_line(run_main, args, words):
    result = run_main(['montecarlo', '--n', '2', *args])
    assert result.returncode == 2, str(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('montecarlo: error: ')
    assert words in lines[0], lines[0]


def test_a_drawn_stick_keeps_its_intervals_in_range():
    plan = _plan(n=200, dispersions=('exit_interval_s=normal:2',), intervals=(0.5, 0.5),
                 turbulence='none')
    drawn = [mc.draw(plan, k) for k in range(plan.n)]
    values = [x[f'exit_interval_{i}_s'] for x in drawn for i in (1, 2)]
    assert min(values) >= 0.0 and max(values) <= 600.0
    assert plan.drawn_names == ['exit_interval_1_s', 'exit_interval_2_s']
    # N(0.5, 2) truncated to [0, 600]: mean 0.5 + 2 phi(0.25) / (1 - Phi(-0.25)) = 1.79.
    assert math.isclose(np.mean(values), 1.79, abs_tol=0.3)
