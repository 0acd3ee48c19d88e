"""``montecarlo``: dispersions, bit-identical chunks, workers and Dask, statistics, files."""

import dataclasses
import json
import math
import os
import signal
import threading
import time

from helpers.dask_cluster import free_port
from helpers.env import TOOLS_BIN
import numpy as np
from para2body_ros.physics import spatial_batch, table1
from para2body_ros.physics.geodesy import LocalTangentPlane
from para2body_ros.physics.scenario import Scenario, WindSettings
from para2body_ros.physics.wind import read_profile_rows
from para2body_ros.studies import dispersions as disp
from para2body_ros.studies import montecarlo as mc
import pytest

PROFILE = 'altitude_m,speed_mps,from_deg\n0,3,270\n60,6,280\n150,9,300\n'
# A small, quick run that exercises every kind of input: configuration fields (absolute and
# relative), the constant wind, a profile layer, the whole profile, the release time and the
# turbulence offset, the reefing cut.
DISPERSIONS = ('filling_time=normal:10%', 'wind_north=uniform:-2:2',
               'wind_speed_scale_2=triangular:0.8:1:1.3', 'wind_direction_offset_deg=normal:8',
               'release_delay_s=normal:0.5', 'line_length=uniform:-5%:5%',
               'reefing_cut_delay_s=uniform:0:1.5')
COMMON = ('--cases', '1', '--release-altitude', '120', '--seed', '42', '--dt', '0.05',
          '--turbulence', 'light', '--target-x', '250', '--progress', 'off')


@pytest.fixture
def profile(tmp_path):
    path = tmp_path / 'profile.csv'
    path.write_text(PROFILE)
    return path


def _plan(profile, n=24, seed=42, dispersions=DISPERSIONS):
    rows = [tuple(r) for r in read_profile_rows(profile)]
    scene = Scenario(release_altitude=120.0, target=(250.0, 0.0),
                     wind=WindSettings(turbulence='light', turbulence_seed=0))
    plan = mc.Plan(config=table1.case(1),
                   dispersions=tuple(disp.parse(t, len(rows)) for t in dispersions), n=n,
                   seed=seed, dt=0.05, t_end=200.0, scenario=scene, profile_rows=rows)
    mc.check(plan)
    return plan


def _records(chunks, plan):
    return [json.dumps(obj) for chunk in chunks for obj in chunk.records(plan)]


def _cli(run_exe, *args, timeout=300):
    return run_exe(['montecarlo', *args], timeout=timeout)


def _one_line_error(result, code=2):
    assert result.returncode == code, str(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('montecarlo: error: '), str(result)
    return lines[0]


# Dispersions and draws.

def test_a_drop_draws_the_same_inputs_whatever_else_is_drawn(profile):
    plan = _plan(profile, n=40)
    fewer = _plan(profile, n=10, dispersions=DISPERSIONS[:2])
    for drop in range(10):
        a, b = mc.draw(plan, drop), mc.draw(fewer, drop)
        assert list(a) == plan.drawn_names
        for name in b:
            assert a[name] == b[name], (drop, name)
    assert mc.draw(plan, 3) != mc.draw(plan, 4)
    other_seed = _plan(profile, n=10, seed=43)
    assert mc.draw(plan, 3) != mc.draw(other_seed, 3)


def test_the_distributions_have_their_moments_and_stay_in_range():
    n = 20000

    def values(text, nominal):
        d = disp.parse(text)
        d.check(nominal)
        return np.array([d.draw(disp.generator(1, i, d.name), nominal) for i in range(n)])
    normal = values('filling_time=normal:0.5', 6.0)
    assert normal.mean() == pytest.approx(6.0, abs=4 * 0.5 / math.sqrt(n))
    assert normal.std() == pytest.approx(0.5, rel=0.03)
    relative = values('filling_time=normal:10%', 6.0)
    assert relative.std() == pytest.approx(0.6, rel=0.03)
    uniform = values('wind_east=uniform:-3:1', 0.0)
    assert uniform.min() >= -3.0 and uniform.max() <= 1.0
    assert uniform.mean() == pytest.approx(-1.0, abs=0.05)
    spread = values('line_length=uniform:-5%:5%', 20.0)
    assert spread.min() >= 19.0 and spread.max() <= 21.0 and spread.max() > 20.9
    tri = values('filling_time=triangular:4:5:8', 6.0)
    assert tri.min() >= 4.0 and tri.max() <= 8.0
    assert tri.mean() == pytest.approx((4 + 5 + 8) / 3, abs=0.03)
    # Truncated to the field's range: wind_shear_exponent lies in [0, 1].
    truncated = values('wind_shear_exponent=normal:0.5', 0.1)
    assert truncated.min() >= 0.0 and truncated.max() <= 1.0
    assert (truncated < 0.1).mean() < 0.5  # the mass below 0 was drawn again, inside


@pytest.mark.parametrize('text, message', [
    ('no_such_field=normal:1', "unknown field 'no_such_field'"),
    ('filling_time=normal:-1', 'sigma -1 is out of range'),
    ('filling_time=uniform:-1:3', 'outside the accepted range of filling_time'),
    ('wind_shear_exponent=uniform:0:2', 'outside the accepted range'),
    ('filling_time=lognormal:1', "distribution 'lognormal' is unknown"),
    ('filling_time=uniform:1', 'uniform:LOW:HIGH'),
    ('filling_time=normal:abc', 'is not a number'),
    ('wind_speed_scale_3=normal:0.1', 'needs --wind-profile'),
    ('filling_time=triangular:3:9:8', 'LOW <= MODE <= HIGH'),
])
def test_bad_dispersions_are_refused_in_one_line(text, message):
    with pytest.raises(disp.DispersionError) as raised:
        d = disp.parse(text)
        d.check(6.0)
    assert message in str(raised.value)
    assert '\n' not in str(raised.value)


# Reproducibility.

def test_chunks_workers_and_dask_give_bit_identical_drops(profile, dask_cluster):
    plan = _plan(profile, n=24)
    one = _records(mc.run_local(plan, mc.chunk_bounds(plan.n, plan.n)), plan)
    statuses = [json.loads(r)['status'] for r in one]
    assert statuses.count('landed') == plan.n
    four = _records(mc.run_local(plan, mc.chunk_bounds(plan.n, 6)), plan)
    assert four == one
    forked = _records(mc.run_local(plan, mc.chunk_bounds(plan.n, 5), workers=2), plan)
    assert forked == one
    # The LocalCluster of --dask local (the session's): the nanny's MALLOC_TRIM_THRESHOLD_
    # (which slows the engine) is not in the workers.
    client = dask_cluster.client
    trim = client.run(lambda: os.environ.get('MALLOC_TRIM_THRESHOLD_'))
    assert list(trim.values()) == [None, None]
    on_dask = _records(mc.run_dask(plan, mc.chunk_bounds(plan.n, 7), client), plan)
    assert on_dask == one
    # The drops differ from one another: the dispersions reach the landing points.
    east = [json.loads(r)['landing_east_m'] for r in one]
    assert np.std(east) > 1.0


@pytest.mark.parametrize('track', ['ground', 'air'])
def test_the_batch_flies_each_drop_as_the_single_case_core_does(profile, track):
    from para2body_ros.physics import engine, SpatialSimulator
    plan = _plan(profile, n=3)
    plan = dataclasses.replace(plan, scenario=plan.scenario.replace(aircraft_track=track))
    chunk = mc.run_chunk(plan, 0, 3)
    gusts = mc._turbulence(plan)
    for k in range(3):
        inputs = mc.draw(plan, k)
        config = mc._config_of(plan, inputs)
        member = mc._ensemble(plan, [inputs], gusts).member(0)
        delay = inputs['release_delay_s']
        wind = member.mean_velocity(plan.release_altitude)
        # Released late (or early): the aircraft flew its ground velocity for the delay, along
        # the heading (east) on a ground track, drifting with the mean wind on an air one.
        air = (engine.crab(config, wind[0], wind[1], 0.0) if track == 'ground'
               else (config.aircraft_speed, 0.0))
        start = (delay * (air[0] + wind[0]), delay * (air[1] + wind[1]))
        if track == 'ground':
            assert start[1] == pytest.approx(0.0, abs=1e-12)
        sim = SpatialSimulator(config, release_altitude=plan.release_altitude,
                               aircraft_start=start, wind=member, released=False,
                               aircraft_track=track)
        sim.release()
        for _ in range(round(inputs['reefing_cut_delay_s'] / plan.dt)):
            sim.step(plan.dt)
        sim.reefing_cut()
        while sim.touchdown is None:
            sim.step(plan.dt)
        assert chunk.east[k] == pytest.approx(sim.touchdown.point[0], rel=1e-9, abs=1e-9)
        assert chunk.north[k] == pytest.approx(sim.touchdown.point[1], rel=1e-9, abs=1e-9)
        assert chunk.time_of_fall[k] == pytest.approx(sim.touchdown.time_of_fall, rel=1e-9)


def test_a_release_delay_in_still_air_moves_the_landing_along_the_track():
    # Galilean: in still air a later release is the same drop, translated by V_a x delay.
    plan = mc.Plan(config=table1.case(1), dispersions=(disp.parse('release_delay_s=uniform:'
                                                                  '-2:2'),),
                   n=4, seed=1, dt=0.05, t_end=100.0,
                   scenario=Scenario(release_altitude=100.0, heading=0.5))
    chunk = mc.run_chunk(plan, 0, 4)
    nominal = spatial_batch.run([table1.case(1)], 0.05, headings=0.5, release_altitudes=100.0,
                                t_end=100.0)
    v_a = table1.case(1).aircraft_speed
    for k in range(4):
        delay = chunk.inputs[k]['release_delay_s']
        assert chunk.east[k] - nominal.landing_point[0, 0] == pytest.approx(
            v_a * delay * math.cos(0.5), abs=1e-7)
        assert chunk.north[k] - nominal.landing_point[1, 0] == pytest.approx(
            v_a * delay * math.sin(0.5), abs=1e-7)
        assert chunk.time_of_fall[k] == pytest.approx(nominal.time_of_fall[0], abs=1e-9)


# Statistics.

def test_cep_and_ellipses_of_known_normal_samples():
    rng = np.random.default_rng(5)
    n = 200_000
    # Circular: CEP50 = sigma sqrt(2 ln 2), CEP95 = sigma sqrt(2 ln 20) (Rayleigh).
    sigma = 10.0
    points = rng.normal(0.0, sigma, (2, n)) + np.array([[30.0], [-40.0]])
    summary = mc.summarize(points, target=(0.0, 0.0))
    mean = summary['mean_point_of_impact_m']
    assert (mean['east'], mean['north']) == pytest.approx((30.0, -40.0), abs=0.1)
    assert summary['cep_about_mean_m']['cep50'] == pytest.approx(
        sigma * math.sqrt(2 * math.log(2)), rel=0.01)
    assert summary['cep_about_mean_m']['cep95'] == pytest.approx(
        sigma * math.sqrt(2 * math.log(20)), rel=0.01)
    # About a target 50 m away from the mean (sigma 10 m): the distance is ~50 m +- 10 m.
    assert summary['cep_about_target_m']['cep50'] == pytest.approx(50.0 + 1.0, abs=1.5)
    assert summary['mean_miss_m'] == pytest.approx(50.0, abs=0.1)
    # Elliptical: sigma 30 m along 30 deg from east, 10 m across.
    a, b, yaw = 30.0, 10.0, math.radians(30.0)
    u, v = rng.normal(0.0, a, n), rng.normal(0.0, b, n)
    points = np.stack([u * math.cos(yaw) - v * math.sin(yaw),
                       u * math.sin(yaw) + v * math.cos(yaw)])
    ellipses = mc.summarize(points)['ellipses']
    for e in ellipses:
        k = e['sigma']
        assert e['semi_major_m'] == pytest.approx(k * a, rel=0.01)
        assert e['semi_minor_m'] == pytest.approx(k * b, rel=0.01)
        assert e['orientation_deg_from_east'] == pytest.approx(30.0, abs=0.5)
        assert e['bearing_deg'] == pytest.approx(60.0, abs=0.5)
        # The share of points inside the k-sigma ellipse is the normal's 1 - exp(-k^2/2).
        q = (u / (k * a)) ** 2 + (v / (k * b)) ** 2
        assert (q <= 1.0).mean() == pytest.approx(e['probability'], abs=0.005)


def test_streamed_percentiles_are_numpys_bit_for_bit():
    from para2body_ros.studies import streaming
    rng = np.random.default_rng(11)
    wanted = (0.0, 5.0, 50.0, 95.0, 99.0, 100.0)
    for n in (1, 2, 3, 10, 4097, 300_000):
        for values in (rng.normal(5.0, 3.0, n), np.round(rng.normal(0.0, 1.0, n), 1),
                       np.concatenate([rng.normal(0.0, 1e-9, n - n // 10),
                                       rng.normal(0.0, 1e6, n // 10)])):
            def blocks():
                return (values[lo:lo + 1000] for lo in range(0, n, 1000))
            got = streaming.percentiles(blocks, n, wanted, float(values.min()),
                                        float(values.max()))
            for p in wanted:
                assert got[p] == float(np.percentile(values, p)), (n, p)


def test_streamed_moments_merge_to_the_sample_covariance():
    from para2body_ros.studies import streaming
    rng = np.random.default_rng(12)
    points = rng.normal(0.0, 1.0, (2, 10_000)) * [[30.0], [5.0]] + [[1e4], [-2e3]]
    moments = streaming.PointMoments()
    for lo in range(0, points.shape[1], 777):
        moments.add(points[:, lo:lo + 777])
    assert moments.n == points.shape[1]
    assert moments.mean == pytest.approx(points.mean(axis=1), rel=1e-14)
    assert moments.covariance == pytest.approx(np.cov(points), rel=1e-11)


def test_the_summary_is_the_same_from_any_chunking(profile):
    # The streamed summary (moments merged chunk by chunk, percentiles from the spool) of a
    # run equals the in-memory summary of its drops: the order statistics bit for bit.
    plan = _plan(profile, n=40)
    chunks = list(mc.run_local(plan, mc.chunk_bounds(plan.n, 7)))
    acc = mc.Accumulator()
    try:
        for chunk in chunks:
            acc.add(chunk)
        streamed = mc.summary_of(acc, plan.target, acc.counts)
    finally:
        acc.close()
    east = np.concatenate([c.east for c in chunks])
    north = np.concatenate([c.north for c in chunks])
    loads = {key: np.concatenate([getattr(c, field) for c in chunks])
             for key, field in mc.LOADS}
    whole = mc.summarize(np.stack([east, north]), plan.target, loads, acc.counts)
    assert streamed['cep_about_target_m'] == whole['cep_about_target_m']
    miss = np.hypot(east - 250.0, north)
    assert streamed['cep_about_target_m']['cep95'] == float(np.percentile(miss, 95.0))
    assert streamed['peak_tension_n'] is not None
    for key, _ in mc.LOADS:
        if whole[key] is None:
            assert streamed[key] is None, key
            continue
        for name in ('p5', 'p50', 'p95', 'p99', 'max'):
            assert streamed[key][name] == whole[key][name], (key, name)
        assert streamed[key]['mean'] == pytest.approx(whole[key]['mean'], rel=1e-14)
    assert streamed['mean_point_of_impact_m'] == pytest.approx(whole['mean_point_of_impact_m'],
                                                               rel=1e-14)
    for a, b in zip(streamed['ellipses'], whole['ellipses']):
        assert a == pytest.approx(b, rel=1e-10)
    for a, b in zip(streamed['cep_about_mean_m'].values(), whole['cep_about_mean_m'].values()):
        assert a == pytest.approx(b, rel=1e-12)
    assert streamed['mean_point_of_impact_m']['east'] == pytest.approx(east.mean(), rel=1e-14)
    assert streamed['cep_about_mean_m']['cep50'] == pytest.approx(
        float(np.median(np.hypot(east - east.mean(), north - north.mean()))), rel=1e-12)


# The command line.

def test_the_command_writes_every_output(run_exe, tmp_path, profile):
    args = [*COMMON, '--n', '30', '--wind-profile', profile, '--chunk-size', '8']
    for d in DISPERSIONS:
        args += ['--disperse', d]
    out = tmp_path / 'out'
    result = _cli(run_exe, *args, '--json', tmp_path / 'a.jsonl', '--csv', tmp_path / 'a.csv',
                  '--geojson', tmp_path / 'a.geojson', '--summary', tmp_path / 's.json',
                  '--plots', out)
    result.check()
    assert 'CEP50 / CEP95 about the target' in result.stdout
    rows = [json.loads(line) for line in (tmp_path / 'a.jsonl').read_text().splitlines()]
    assert [r['drop'] for r in rows] == list(range(30))
    names = [d.split('=')[0] for d in DISPERSIONS] + ['turbulence_offset_s']
    for key in names + ['landing_east_m', 'landing_north_m', 'time_of_fall_s',
                        'landing_speed_mps', 'peak_tension_n', 'z_eq_m', 'miss_distance_m']:
        assert key in rows[0], key
    # Every key of sweep --to-ground's objects but its grid (scan), the table's printed S_De
    # and V_e, and its state at 5 s.
    ground = {'case', 'status', 'error', 'L', 't_f_s', 'momentum_form', 'dt_s', 'S_De_ft',
              'V_e_fps', 'reef_time_s', 'reef_time_clamped', 'initial_tension_over_W_c',
              'z_eq_ft', 'z_eq_over_SDe', 't_eq_s', 'theta_max_deg', 'peak_tension_lbf',
              'peak_tension_time_s', 'class', 'release_altitude_m', 'landing_east_m',
              'landing_north_m', 'time_of_fall_s', 'landing_speed_mps', 'miss_distance_m'}
    assert ground <= set(rows[0])
    assert rows[0]['case'] == 1 and rows[0]['t_f_s'] == rows[0]['filling_time']
    assert list(rows[0])[1:len(names) + 1] == names
    header = (tmp_path / 'a.csv').read_text().splitlines()[0].split(',')
    assert header[:len(names) + 1] == ['drop'] + names
    summary = json.loads((tmp_path / 's.json').read_text())
    east = np.array([r['landing_east_m'] for r in rows])
    north = np.array([r['landing_north_m'] for r in rows])
    assert summary['mean_point_of_impact_m']['east'] == pytest.approx(east.mean(), rel=1e-12)
    miss = np.hypot(east - 250.0, north)
    assert summary['cep_about_target_m']['cep50'] == pytest.approx(np.median(miss), rel=1e-12)
    geo = json.loads((tmp_path / 'a.geojson').read_text())
    kinds = [f['properties']['kind'] for f in geo['features']]
    assert kinds.count('impact') == 30 and kinds.count('ellipse') == 3
    assert 'target' in kinds and 'mean_point_of_impact' in kinds
    first = geo['features'][0]
    lon, lat = first['geometry']['coordinates']
    assert lat == pytest.approx(mc.DEFAULT_DROP_ZONE[0], abs=0.01)
    assert lon == pytest.approx(mc.DEFAULT_DROP_ZONE[1], abs=0.01)
    # Where sim_node's NavSatFix of that map point would be (one tangent plane).
    plane = LocalTangentPlane((*mc.DEFAULT_DROP_ZONE, 0.0))
    expected = plane.geodetic(first['properties']['east_m'], first['properties']['north_m'])
    assert (lat, lon) == pytest.approx(expected[:2], abs=1e-9)
    for name in ('landing_scatter.png', 'peak_tension.png', 'landing_speed.png'):
        assert (out / name).stat().st_size > 1000


def _csv_cell(value):
    return '' if value is None else str(value)


def test_parquet_holds_the_csv_and_json_rows(run_exe, tmp_path, profile):
    import csv

    import pyarrow.parquet as pq
    args = [*COMMON, '--n', '23', '--wind-profile', profile, '--chunk-size', '6',
            '--disperse', 'filling_time=normal:10%', '--disperse', 'wind_east=normal:2',
            '--disperse', 'cargo_mass=uniform:-60%:60%']
    _cli(run_exe, *args, '--json', tmp_path / 'a.jsonl', '--csv', tmp_path / 'a.csv',
         '--parquet', tmp_path / 'a.parquet', '--workers', '2').check()
    rows = [json.loads(line) for line in (tmp_path / 'a.jsonl').read_text().splitlines()]
    with open(tmp_path / 'a.csv', newline='') as stream:
        table_rows = list(csv.reader(stream))
    header = table_rows[0]
    # pandas-free: pyarrow alone reads it, one row group per chunk, the CSV's columns.
    table = pq.read_table(tmp_path / 'a.parquet')
    assert table.num_rows == 23
    assert table.column_names == header
    assert pq.ParquetFile(tmp_path / 'a.parquet').metadata.num_row_groups == 4
    types = {f.name: str(f.type) for f in table.schema}
    assert types['drop'] == 'int64' and types['case'] == 'int64'
    assert types['status'] == 'string' and types['class'] == 'string'
    assert types['reef_time_clamped'] == 'bool'
    assert types['landing_east_m'] == 'double' and types['filling_time'] == 'double'
    records = table.to_pylist()
    assert all(r['status'] == 'landed' for r in records)
    assert [r['drop'] for r in records] == list(range(23))
    for record, obj, cells in zip(records, rows, table_rows[1:]):
        assert record == {c: obj.get(c) for c in header}
        assert [_csv_cell(record[c]) for c in header] == cells
    # Nulls stay nulls (from 120 m no drop reaches equilibrium).
    assert all(r['z_eq_m'] is None for r in records)


def test_a_parquet_path_that_cannot_be_written_is_one_line_exit_2(run_main, tmp_path):
    result = _cli(run_main, '--n', '3', '--json', tmp_path / 'a.jsonl', '--parquet',
                  tmp_path / 'no' / 'a.parquet')
    assert '--parquet: cannot write' in _one_line_error(result)
    assert not (tmp_path / 'a.jsonl').exists()


def test_a_dispersion_file_and_dask_local_give_the_local_numbers(run_exe, tmp_path, profile):
    (tmp_path / 'd.yaml').write_text(
        'dispersions:\n  filling_time: normal:10%\n'
        '  wind_north: {distribution: uniform, low: -2, high: 2}\n'
        '  release_delay_s: {distribution: normal, sigma: 0.5}\n')
    args = [*COMMON, '--n', '12', '--wind-profile', profile, '--dispersions',
            tmp_path / 'd.yaml', '--chunk-size', '5']
    _cli(run_exe, *args, '--json', tmp_path / 'local.jsonl').check()
    _cli(run_exe, *args, '--json', tmp_path / 'dask.jsonl', '--dask', 'local').check()
    local = (tmp_path / 'local.jsonl').read_text()
    assert local == (tmp_path / 'dask.jsonl').read_text()
    first = json.loads(local.splitlines()[0])
    assert list(first)[1:5] == ['filling_time', 'wind_north', 'release_delay_s',
                                'turbulence_offset_s']


def test_a_dask_scheduler_and_two_workers_give_the_local_numbers(run_exe, tmp_path, profile,
                                                                 dask_cluster):
    args = [*COMMON, '--n', '12', '--wind-profile', profile, '--chunk-size', '4',
            '--disperse', 'filling_time=normal:10%', '--disperse', 'wind_east=normal:2']
    _cli(run_exe, *args, '--json', tmp_path / 'local.jsonl').check()
    _cli(run_exe, *args, '--json', tmp_path / 'dask.jsonl', '--dask-scheduler',
         dask_cluster.address).check()
    assert (tmp_path / 'local.jsonl').read_text() == (tmp_path / 'dask.jsonl').read_text()


def test_a_worker_killed_mid_run_changes_nothing(tmp_path, profile, dask_cluster):
    # SIGKILL the worker process that is computing a chunk: the scheduler gives the chunk to
    # another worker (the nanny restarts the dead one), and the numbers are the same.
    plan = _plan(profile, n=64)
    bounds = mc.chunk_bounds(plan.n, 4)
    local = _records(mc.run_local(plan, bounds), plan)
    client = dask_cluster.client
    chunks = mc.run_dask(plan, bounds, client)
    first = next(chunks)  # the run is under way
    # The client goes on taking the chunks (it submits more as they come back) while this
    # thread looks for a busy worker to kill.
    rest = []
    consumer = threading.Thread(target=lambda: rest.extend(chunks))
    consumer.start()
    killed = None
    deadline = time.monotonic() + 60.0
    while killed is None and consumer.is_alive() and time.monotonic() < deadline:
        busy = [w for w, tasks in client.processing().items() if tasks]
        if busy:
            pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
            os.kill(pid, signal.SIGKILL)
            killed = pid
        else:
            time.sleep(0.05)
    consumer.join(timeout=300)
    assert killed is not None, 'no worker was busy'
    assert not consumer.is_alive()
    on_dask = _records([first, *rest], plan)
    assert on_dask == local


@pytest.mark.parametrize('args, message', [
    (['--disperse', 'bogus=normal:1'], "unknown field 'bogus'"),
    (['--disperse', 'filling_time=normal:-0.5'], 'sigma -0.5 is out of range'),
    (['--disperse', 'filling_time=uniform:-2:3'], 'outside the accepted range'),
    (['--n', '0'], "--n: '0' is out of range"),
    (['--n', '-5'], "--n: '-5' is out of range"),
    (['--geojson', '/no/such/folder/a.geojson'], "no writable folder '/no/such/folder'"),
    (['--aircraft-track', 'drift'],
     "--aircraft-track: invalid choice: 'drift' (choose from 'ground', 'air')"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(run_main, tmp_path, args, message):
    result = _cli(run_main, '--n', '3', *args, '--json', tmp_path / 'a.jsonl', '--csv',
                  tmp_path / 'a.csv', '--parquet', tmp_path / 'a.parquet')
    assert message in _one_line_error(result)
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())


def test_the_example_dispersion_file_loads_and_flies():
    from helpers.paths import share_dir
    loaded = disp.load(share_dir() / 'config' / 'dispersions.yaml')
    assert len(loaded) >= 8 and {d.kind for d in loaded} == {'normal', 'uniform', 'triangular'}
    plan = mc.Plan(config=table1.case(1), dispersions=tuple(loaded), n=4, seed=0,
                   dt=0.05, t_end=100.0, scenario=Scenario(release_altitude=100.0))
    mc.check(plan)
    assert (mc.run_chunk(plan, 0, 4).status == 0).all()


def test_a_bad_dispersion_file_is_one_line_exit_2(run_main, tmp_path):
    path = tmp_path / 'd.yaml'
    path.write_text('filling_time: normal:0.5\nno_such: uniform:1:2\n')
    line = _one_line_error(_cli(run_main, '--n', '3', '--dispersions', path))
    assert "unknown field 'no_such'" in line and 'd.yaml' in line


def test_an_unreachable_scheduler_is_one_line_exit_2_within_10_s(run_exe, tmp_path):
    port = free_port()
    start = time.monotonic()
    result = _cli(run_exe, '--n', '3', '--json', tmp_path / 'a.jsonl', '--dask-scheduler',
                  f'tcp://127.0.0.1:{port}', timeout=60)
    elapsed = time.monotonic() - start
    line = _one_line_error(result)
    assert f'127.0.0.1:{port}' in line
    assert not (tmp_path / 'a.jsonl').exists()
    # The allowance: 5 s of connection timeout plus two interpreter starts on a loaded machine.
    assert elapsed < 10.0 + 20.0


def test_the_package_imports_no_dask_nor_pyarrow_unless_asked(run_exe):
    code = ('import sys; import para2body_ros.studies.montecarlo as m; '
            'import para2body_ros.studies.sweep as s; '
            "print(any(k.startswith(('dask', 'distributed', 'pyarrow')) for k in sys.modules))")
    result = run_exe([str(TOOLS_BIN / 'python'), '-c', code])
    assert result.stdout.strip().splitlines()[-1] == 'False', str(result)


# The robust optimiser.

def test_the_robust_optimiser_scores_every_candidate_on_the_same_drops(tmp_path):
    from para2body_ros.studies import optimize
    dispersions = [disp.parse(t) for t in ('filling_time=normal:10%', 'wind_east=normal:2',
                                           'release_delay_s=normal:0.5')]
    report = optimize.robust(table1.case(1), (2.0, 10.0), 4.0, dispersions=dispersions,
                             samples=12, seed=3, statistic='p95_z_eq', release_altitude=300.0,
                             dt=0.05, refinements=1, fine_points=3)
    coarse = {c[0]: c[2] for c in report['scans'][0]['candidates']}
    fine = {c[0]: c[2] for c in report['scans'][1]['candidates']}
    # Common random numbers: a candidate scored twice gets the same score, bit for bit.
    for t in set(coarse) & set(fine):
        assert coarse[t] == fine[t]
    assert report['value'] == min(list(coarse.values()) + list(fine.values()))
    # The optimum's score is the statistic of a Monte Carlo run of that configuration.
    config = dataclasses.replace(table1.case(1), filling_time=report['t_f_s'])
    plan = mc.Plan(config=config, dispersions=tuple(dispersions), n=12, seed=3, dt=0.05,
                   t_end=mc.drops.fall_bound(table1.case(1), 300.0),
                   scenario=Scenario(release_altitude=300.0))
    chunk = mc.run_chunk(plan, 0, 12)
    loss = np.where(np.isfinite(chunk.altitude_loss), chunk.altitude_loss, np.inf)
    assert report['value'] == float(np.percentile(loss, 95.0, method='inverted_cdf'))
    with pytest.raises(disp.DispersionError, match='would replace'):
        optimize.robust(table1.case(1), (2.0, 10.0), 4.0, samples=4,
                        dispersions=[disp.parse('filling_time=uniform:3:5')])


def test_optimize_dispersions_on_the_command_line(run_exe, tmp_path):
    path = tmp_path / 'd.yaml'
    path.write_text('filling_time: normal:10%\nwind_north: uniform:-2:2\n')
    result = run_exe(['optimize', '--cases', '1', '--t-f', '3:9', '--step', '3', '--dispersions',
                      path, '--samples', '8', '--release-altitude', '250', '--dt', '0.05',
                      '--statistic', 'cep95', '--json', tmp_path / 'r.json'], timeout=300)
    result.check()
    assert 'robust: cep95' in result.stdout and '<- best' in result.stdout
    assert 'released at 250 m on the ground track' in result.stdout  # the scene's default
    report = json.loads((tmp_path / 'r.json').read_text())
    assert report['statistic'] == 'cep95' and 3.0 <= report['t_f_s'] <= 9.0
    assert math.isfinite(report['value']) and report['value'] > 0.0
    path.write_text('filling_time: uniform:3:5\n')
    bad = run_exe(['optimize', '--cases', '1', '--dispersions', path, '--json',
                   tmp_path / 'bad.json'])
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, str(bad)
    assert 'would replace' in bad.stderr and not (tmp_path / 'bad.json').exists()


def test_the_robust_optimiser_flies_the_aircraft_track_it_is_given():
    # A crosswind: the crabbing aircraft ('ground') and the drifting one ('air') release the
    # cargo with other air velocities, so the scores differ; in still air the two are the same
    # flight, bit for bit.
    from para2body_ros.studies import optimize
    base = table1.case(1)

    def scores(text, track):
        report = optimize.robust(base, (3.0, 9.0), 3.0, dispersions=[disp.parse(text)],
                                 samples=6, seed=3, statistic='cep95', release_altitude=200.0,
                                 dt=0.05, refinements=0, aircraft_track=track)
        assert report['aircraft_track'] == track
        return [v for _, _, v in report['scans'][0]['candidates']]
    windy = 'wind_north=uniform:8:12'
    assert scores(windy, 'ground') != scores(windy, 'air')
    still = 'line_stiffness=normal:5%'
    assert scores(still, 'ground') == scores(still, 'air')


def test_the_default_chunks_are_wide_and_two_per_worker():
    assert mc.chunk_bounds(10_000, mc.default_chunk_size(10_000, 2)) == [
        (0, 2500), (2500, 5000), (5000, 7500), (7500, 10_000)]
    assert mc.default_chunk_size(1_000_000, 2) == mc.WIDEST_CHUNK
    assert mc.default_chunk_size(600, 1) == 600
    assert mc.default_chunk_size(9_000, 1) == mc.WIDEST_CHUNK
    assert mc.default_chunk_size(3, 4) == 1


def test_a_drawn_wind_the_track_cannot_crab_into_fails_that_drop_alone():
    # wind_north drawn uniform in [0, 100] m/s: the drops above the horizontal airspeed (67 m/s)
    # fail with the crab's one-line reason, the others land; 'air' flies them all (drifting).
    dispersions = (disp.parse('wind_north=uniform:0:100'),)
    for track in ('ground', 'air'):
        plan = mc.Plan(config=table1.case(1), dispersions=dispersions, n=12, seed=5, dt=0.05,
                       t_end=200.0, scenario=Scenario(release_altitude=150.0,
                                                      aircraft_track=track))
        mc.check(plan)
        chunk = mc.run_chunk(plan, 0, plan.n)
        north = [x['wind_north'] for x in chunk.inputs]
        for k, wind in enumerate(north):
            error = chunk.errors[k]
            if track == 'ground' and wind >= table1.case(1).aircraft_speed:
                assert error is not None and "aircraft_track = 'ground' cannot be flown" in error
                assert '\n' not in error and 'crosswind' in error
            else:
                assert error is None and chunk.status[k] == 0, (track, wind, error)
        assert any(w >= 67.056 for w in north) and any(w < 67.056 for w in north)
