"""
The options ``carp``, ``sweep``, ``montecarlo`` and ``optimize`` share: one spelling, one frame.

In-process through each tool's ``main(argv)``: ``--cases``, ``--release-altitude``, the target
in ``map`` (``--target-x/-y``) accept and refuse the same values everywhere, with one line; the
old spellings still work for one release, with one note on stderr.
"""

import json
import random

from para2body_ros.physics.scenario import QUANTITIES
from para2body_ros.studies import carp, montecarlo, optimize, sweep
import pytest

TOOLS = {'carp': carp, 'sweep': sweep, 'montecarlo': montecarlo, 'optimize': optimize}


def _run(capsys, tool, *args):
    """Return ``(exit code, stdout, stderr lines)`` of ``tool.main(args)``."""
    try:
        code = TOOLS[tool].main([str(a) for a in args])
    except SystemExit as stop:
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, [line for line in err.splitlines() if line.strip()]


def _refused(capsys, tool, *args):
    code, out, err = _run(capsys, tool, *args)
    assert code == 2, (tool, args, code, err)
    assert len(err) == 1 and err[0].startswith(f'{tool}: error: '), (tool, args, err)
    return err[0]


# A value each tool must refuse before any work, and the words of the refusal.
_REFUSED = [
    (('--cases', '59'), 'case 59 is out of range: accepted 1 to 58'),
    (('--cases', 'x'), "case 'x' is not a number: accepted 1 to 58, N-M, or all"),
    (('--release-altitude', '0'), "--release-altitude: '0' is out of range: accepted "
                                  '(0, 100000] m'),
    (('--release-altitude', 'nan'), "--release-altitude: 'nan' is out of range"),
    (('--cases', '2', '--params-file', 'p.yaml'), '--cases and --params-file exclude each '
                                                  'other: give one'),
]
_GROUND = {'sweep': ('--to-ground',), 'carp': (), 'montecarlo': (), 'optimize': ()}


@pytest.mark.parametrize('tool', TOOLS)
@pytest.mark.parametrize('args, words', _REFUSED)
def test_the_shared_options_refuse_alike(capsys, tool, args, words):
    if tool == 'optimize' and args[0] == '--release-altitude':
        args = args + ('--dispersions', 'd.yaml')
    line = _refused(capsys, tool, *_GROUND[tool], *args)
    assert words in line, line


@pytest.mark.parametrize('tool', ['carp', 'sweep', 'montecarlo'])
@pytest.mark.parametrize('args, words', [
    (('--target-x', '2e6'), "--target-x: '2e6' is out of range: accepted [-1e+06, 1e+06] m"),
    (('--target-y', 'north'), "--target-y: 'north' is not a number"),
])
def test_the_target_refuses_alike(capsys, tool, args, words):
    line = _refused(capsys, tool, *_GROUND[tool], *args)
    assert words in line, line


@pytest.mark.parametrize('tool', ['carp', 'montecarlo', 'optimize'])
def test_a_tool_of_one_configuration_takes_one_case(capsys, tool):
    line = _refused(capsys, tool, '--cases', '1-3')
    assert "--cases: '1-3' is 3 cases: accepted one (1 to 58); sweep runs several" in line, line
    line = _refused(capsys, tool, '--cases', 'all')
    assert "'all' is 58 cases: accepted one" in line, line


@pytest.mark.parametrize('tool', ['carp', 'montecarlo'])
def test_a_geodetic_target_needs_both_halves(capsys, tool):
    line = _refused(capsys, tool, '--target-lat', '1')
    assert '--target-lat and --target-lon go together: give both' in line, line
    line = _refused(capsys, tool, '--target-lat', '1', '--target-lon', '1', '--target-x', '3')
    assert 'exclude each other' in line, line


def test_every_tool_takes_the_same_release_altitudes_and_targets(capsys):
    """Generated values about the ends of each range: every tool agrees with the scene's."""
    rng = random.Random(20261222)
    parsers = {name: tool.build_parser() for name, tool in TOOLS.items()}
    for option, quantity in (('--release-altitude', 'release_altitude_m'),
                             ('--target-x', 'target_x'), ('--target-y', 'target_y')):
        q = QUANTITIES[quantity]
        values = [q.low, q.high, q.low - 1e-9, q.high + 1e-9, 0.0, -0.0, float('inf')]
        values += [rng.uniform(q.low - 10, q.high + 10) for _ in range(20)]
        for value in values:
            expected = q.contains(value)
            for name, parser in parsers.items():
                if option not in parser._option_string_actions:
                    continue
                try:
                    parsed = parser.parse_args([option, repr(value)])
                    accepted = True
                except SystemExit:
                    accepted = False
                capsys.readouterr()
                assert accepted == expected, (name, option, value)
                if accepted:
                    assert getattr(parsed, option[2:].replace('-', '_')) == value


def test_carp_old_spellings_still_work_with_a_note(capsys):
    code, new, err = _run(capsys, 'carp', '--json', '--cases', '26', '--release-altitude', '400',
                          '--target-x', '120')
    assert code == 0 and not err, err
    code, old, err = _run(capsys, 'carp', '--json', '--case', '26', '--altitude', '400',
                          '--target-x', '120')
    assert code == 0 and json.loads(old) == json.loads(new)
    assert err == ['carp: note: --case is deprecated and will be removed in the next release: '
                   'use --cases',
                   'carp: note: --altitude is deprecated and will be removed in the next '
                   'release: use --release-altitude'], err
    record = json.loads(new)
    assert record['case'] == 26 and record['release_altitude_m'] == 400.0
    assert record['target_x_m'] == 120.0 and record['target_y_m'] == 0.0


def test_the_target_is_in_map_and_the_old_relative_one_is_the_same_number(capsys, tmp_path):
    common = ('--cases', '1', '--release-altitude', '40', '--dt', '0.05')
    outputs = {}
    for spelling in (('--target-x', '30', '--target-y', '-4'),
                     ('--target-east', '30', '--target-north', '-4')):
        path = tmp_path / f'{spelling[0]}.jsonl'
        code, _, err = _run(capsys, 'montecarlo', *common, '--n', '3', '--progress', 'off',
                            *spelling, '--json', path)
        assert code == 0, err
        outputs[spelling[0]] = path.read_text()
        if spelling[0] == '--target-east':
            assert len(err) == 2 and all('deprecated' in line and 'use --target-' in line
                                         for line in err), err
    assert outputs['--target-x'] == outputs['--target-east']
    first = json.loads(outputs['--target-x'].splitlines()[0])
    assert first['miss_distance_m'] == pytest.approx(
        ((first['landing_east_m'] - 30.0) ** 2 + (first['landing_north_m'] + 4.0) ** 2) ** 0.5)
    rows = {}
    for spelling in (('--target-x', '30'), ('--target-east', '30')):
        path = tmp_path / f'sweep{spelling[0]}.jsonl'
        code, _, err = _run(capsys, 'sweep', *common, '--to-ground', *spelling, '--json', path)
        assert code == 0, err
        rows[spelling[0]] = json.loads(path.read_text())
    assert rows['--target-x'] == rows['--target-east']
    assert rows['--target-x']['miss_distance_m'] is not None
