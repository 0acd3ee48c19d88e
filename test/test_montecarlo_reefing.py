"""
Staged reefing in the studies: params files, per-stage dispersions, per-stage peak percentiles.

``montecarlo``, ``sweep`` and ``carp`` take a canopy's reefing stages from ``--params-file``
(sim_node's ``reefing_stage_*`` arrays, or ``reefing_stages`` in a plain YAML); Monte Carlo
disperses each stage's cutter delay, filling time or fill constant and ratio
(``reefing_stage_cut_delay_K`` ...), reports each drop's disreef times and per-stage peaks and,
in its summary, the peak tension's percentiles per stage.
"""

import json

import numpy as np
from para2body_ros.physics import EventKind, SpatialSimulator, table1
from para2body_ros.physics.reefing import ReefingStage as Stage
from para2body_ros.physics.scenario import Scenario
from para2body_ros.studies import dispersions as disp
from para2body_ros.studies import montecarlo as mc
from para2body_ros.studies import scans
import pytest

STAGES = (Stage(growth=2.0, fill_time=2.0, cut_delay=0.0),
          Stage(ratio=0.3, growth=2.0, fill_time=3.0, cut_delay=4.0))
ROS_FILE = """\
sim_node:
  ros__parameters:
    case: 1
    reefing_stage_ratios: [0.0, 0.3]
    reefing_stage_fill_times: [2.0, 3.0]
    reefing_stage_cut_delays: [0.0, 4.0]
    reefing_stage_growths: [2.0, 2.0]
"""
PLAIN_FILE = """\
case: 1
reefing_stages:
  - {growth: 2.0, fill_time: 2.0, cut_delay: 0.0}
  - {ratio: 0.3, growth: 2.0, fill_time: 3.0, cut_delay: 4.0}
"""


def staged_plan(dispersions, n=16):
    config = table1.case(1, reefing_stages=STAGES)
    plan = mc.Plan(config=config, dispersions=tuple(
        disp.parse(t, 0, len(config.stages)) for t in dispersions), n=n, seed=7, dt=0.02,
        t_end=200.0, scenario=Scenario(release_altitude=300.0))
    mc.check(plan)
    return plan


@pytest.mark.parametrize('text', [ROS_FILE, PLAIN_FILE])
def test_a_params_file_gives_the_stages(tmp_path, text):
    path = tmp_path / 'staged.yaml'
    path.write_text(text)
    case, config = scans.base_from_params(path)
    assert case == 1
    assert [s.cut_delay for s in config.stages] == [0.0, 4.0]
    assert [s.law for s in config.stages] == [2.0, 2.0]
    assert config.stages[1].area == pytest.approx(0.3 * config.full_open_area, rel=1e-15)


@pytest.mark.parametrize('text, message', [
    ('case: 1\nreefing_stage_ratios: [0.0, 0.3]\nreefing_stage_cut_delays: [1.0]\n',
     r'reefing_stage_cut_delays = \[1\.0\] is out of range: accepted 2 entries'),
    ('case: 1\nreefing_stage_ratios: 0.3\n',
     r'reefing_stage_ratios = 0\.3 is not accepted: accepted a list of numbers'),
    ('case: 1\nreefing_stages: [{ratio: 0.5}, {ratio: 0.4}]\n',
     r'reefing_stages\[2\]\.ratio = 0\.4 is out of range'),
    ('case: 1\nreefing_stages: [{ratio: 0.5}]\nreefing_stage_ratios: [0.5]\n',
     r'exclude each other'),
])
def test_bad_stages_in_a_params_file_are_one_line(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(scans.ScanError, match=message) as error:
        scans.base_from_params(path)
    assert '\n' not in str(error.value)


def test_per_stage_dispersions_reach_each_drops_stages():
    plan = staged_plan(['reefing_stage_cut_delay_2=uniform:3:5',
                        'reefing_stage_fill_time_1=normal:10%',
                        'reefing_stage_ratio_2=uniform:0.25:0.35'])
    chunk = mc.run_chunk(plan, 0, plan.n)
    assert np.all(chunk.status == 0)
    for k in range(plan.n):
        x = chunk.inputs[k]
        config = chunk.configs[k]
        assert config.stages[1].cut_delay == x['reefing_stage_cut_delay_2']
        assert config.stages[0].fill_time == x['reefing_stage_fill_time_1']
        assert config.stages[1].area == pytest.approx(
            x['reefing_stage_ratio_2'] * config.full_open_area, rel=1e-15)
        # The drop's disreefs: stage 1 at release, stage 2 at its drawn delay (to the step).
        assert chunk.disreef_time[k, 0] == 0.0
        assert chunk.disreef_time[k, 1] == pytest.approx(x['reefing_stage_cut_delay_2'],
                                                         abs=1e-9)
    delays = [x['reefing_stage_cut_delay_2'] for x in chunk.inputs]
    assert 3.0 <= min(delays) < max(delays) <= 5.0
    # A drop of the batch is the single-drop API's drop of its own configuration.
    k = 3
    sim = SpatialSimulator(chunk.configs[k], release_altitude=300.0)
    sim.run(plan.dt, stop_on=(EventKind.GROUND,))
    assert chunk.east[k] == sim.touchdown.point[0]
    assert chunk.time_of_fall[k] == sim.touchdown.time_of_fall


def test_the_summary_has_the_peak_tension_percentiles_per_stage():
    plan = staged_plan(['reefing_stage_cut_delay_2=uniform:3:5'], n=20)
    chunks = list(mc.run_local(plan, mc.chunk_bounds(plan.n, 7)))
    acc = mc.Accumulator(plan.stage_count)
    for chunk in chunks:
        acc.add(chunk)
    try:
        summary = mc.summary_of(acc, None, acc.counts)
    finally:
        acc.close()
    per_stage = summary['stage_peak_tension_n']
    assert list(per_stage) == ['stage_1', 'stage_2', 'stage_3']
    assert per_stage['stage_1'] is None  # cut at release: no step of its own
    peaks = np.concatenate([c.stage_peak_tension[:, 1] for c in chunks])
    assert per_stage['stage_2']['p50'] == np.percentile(peaks, 50)
    assert per_stage['stage_2']['max'] == peaks.max()
    assert summary['peak_tension_n']['max'] == max(per_stage['stage_2']['max'],
                                                   per_stage['stage_3']['max'])
    records = [r for c in chunks for r in c.records(plan)]
    assert records[0]['stage_2_peak_tension_n'] == chunks[0].stage_peak_tension[0, 1]
    assert set(mc.columns(plan)) >= {'stage_1_cut_time_s', 'stage_2_cut_time_s',
                                     'stage_1_peak_tension_n', 'stage_3_peak_tension_n'}
    assert any('stage_2 peak_tension_n (N): p5' in line for line in mc.format_summary(summary))


@pytest.mark.parametrize('text, message', [
    ('reefing_stage_cut_delay_3=normal:1', 'stage 3 is out of range: accepted 1 to 2'),
    ('reefing_stage_fill_constant_1=normal:1', 'stage 1 has no fill constant'),
])
def test_bad_per_stage_dispersions_are_one_line(text, message):
    with pytest.raises(disp.DispersionError, match=message):
        staged_plan([text])


def test_the_montecarlo_command_takes_the_stages_from_a_params_file(run_exe, tmp_path):
    path = tmp_path / 'staged.yaml'
    path.write_text(ROS_FILE)
    result = run_exe(['montecarlo', '--params-file', str(path), '--n', '6', '--seed', '3',
                      '--dt', '0.05', '--release-altitude', '200', '--progress', 'off',
                      '--disperse', 'reefing_stage_cut_delay_2=uniform:3:5',
                      '--json', str(tmp_path / 'd.jsonl'), '--summary', str(tmp_path / 's.json')],
                     timeout=300)
    result.check()
    assert 'stage_3 peak_tension_n (N): p5' in result.stdout
    rows = [json.loads(line) for line in (tmp_path / 'd.jsonl').read_text().splitlines()]
    assert [r['stage_2_cut_time_s'] for r in rows] == pytest.approx(
        [r['reefing_stage_cut_delay_2'] for r in rows], abs=1e-9)
    summary = json.loads((tmp_path / 's.json').read_text())
    assert set(summary['stage_peak_tension_n']) == {'stage_1', 'stage_2', 'stage_3'}
