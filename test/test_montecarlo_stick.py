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


def test_each_bundle_is_the_physics_sticks_bundle():
    """No dispersion, a constant wind: drop 0's bundles are stick.run's, to 1e-9 m."""
    plan = _plan(n=1, dispersions=(), turbulence='none', heading=0.4)
    chunk = mc.run_chunk(plan, 0, 1)
    flown = stick.run(table1.case(1), plan.dt, exit_intervals=plan.exit_intervals,
                      heading=0.4, release_altitude=150.0, wind=wind.ConstantWind(3.0, 0.0),
                      target=(300.0, 0.0), cut_delays=0.0, t_end=200.0)
    points = flown.landing_points
    assert np.allclose(chunk.bundle_east[0], points[0], rtol=0.0, atol=1e-9)
    assert np.allclose(chunk.bundle_north[0], points[1], rtol=0.0, atol=1e-9)
    length, width, _, _ = flown.footprint
    assert chunk.stick_length[0] == pytest.approx(length, abs=1e-9)
    assert chunk.stick_width[0] == pytest.approx(width, abs=1e-9)
    track = mc.flight.nominal_track(plan)
    assert chunk.in_zone[0] == float(stick.in_zone(points, track, (300.0, 0.0), *ZONE))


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
    summary = json.loads(stick_run['summary.json'])
    assert summary['stick']['drop_zone_length_m'] == 457.2
    assert summary['stick']['drop_zone_track'] == pytest.approx([1.0, 0.0])  # east, 2 m/s tail
    assert 'stick' not in json.loads(today['summary.json'])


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
