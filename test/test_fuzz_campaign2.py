"""
The second, independent fuzz campaign of issue 17 (its own seeds and generators): regressions.

Each test here holds one mechanism that the campaign found missing (see the notes of the
campaign): generated, seeded inputs of one class, each of which must end in the documented
one-line refusal or a result, never in another exception.
"""

import random

from para2body_ros.physics.wind import read_profile_rows, WindFileError
from para2body_ros.studies import dispersions, scans
from para2body_ros.user_files import loads_yaml, UserFileError
import pytest

SEED = 20_917

# Text values that rclpy's params-file reader parses again with PyYAML and does not survive:
# control characters, aliases, tags, YAML syntax, integers beyond int64 in arrays.
_CONTROL = [chr(c) for c in (0, 1, 7, 8, 0x0b, 0x0c, 0x1b, 0x7f, 0x85, 0xfffe)]
_SYNTAX = ['*x', '&a', '!!binary x', '!!int x', '!!float x', '!!timestamp x', 'a: b: c', '? a',
           '%YAML 1.1', '@x', '`x', '- a\n- b: c\n d', '{a: 1', '"', "'"]


def _hostile_text(rng):
    kind = rng.randrange(3)
    if kind == 0:
        return rng.choice(['x', '', '1', 'a b']) + rng.choice(_CONTROL) + rng.choice(['', 'y'])
    if kind == 1:
        return rng.choice(_SYNTAX) + rng.choice(['', ' z', '1'])
    big = str(2 ** rng.randint(64, 200) + rng.randrange(1000))
    return f'[1, {"-" if rng.random() < 0.5 else ""}{big}]'


def _quoted(text):
    escaped = ''.join(c if c.isprintable() and c not in '"\\' else f'\\u{ord(c):04x}'
                      for c in text)
    return f'"{escaped}"'


@pytest.mark.parametrize('index', range(40))
def test_a_params_file_value_rclpy_cannot_parse_again_is_one_line(tmp_path, index):
    rng = random.Random(SEED * 1000 + index)
    name = rng.choice(['wind_profile_file', 'filling_time', 'case', 'turbulence', 'cargo_mass'])
    node = rng.choice(['sim_node', '/**', 'carp_release', '/drop1/sim_node'])
    path = tmp_path / 'params.yaml'
    path.write_text(f'{node}:\n  ros__parameters:\n    {name}: {_quoted(_hostile_text(rng))}\n'
                    '    case: 1\n', encoding='utf-8')
    try:
        scans.load_params(path)
    except scans.ScanError as error:
        assert '\n' not in str(error)
        assert str(path) in str(error)


_TAGS = ['!!int', '!!float', '!!bool', '!!null', '!!timestamp', '!!binary', '!!str', '!!set',
         '!!omap', '!!pairs', '!!seq', '!!map', '!!merge', '!!value', '!!python/none', '!x']
_SCALARS = ['', '""', '"-"', '"+"', '"_"', ':', 'x', '0x', '0b', '1:2:x', '.', '"1e400"', '~',
            '2001-02-30', '"\\t"', '1_0', '[a]', '{a: 1}', '"-0"', '.inf']


def _tagged(rng):
    return f'{rng.choice(_TAGS)} {rng.choice(_SCALARS)}'.rstrip()


@pytest.mark.parametrize('index', range(60))
def test_an_explicit_tag_on_any_scalar_is_a_one_line_refusal_in_every_yaml_reader(
        tmp_path, index):
    rng = random.Random(SEED * 2000 + index)
    value = _tagged(rng)
    try:
        loads_yaml('t.yaml', value)
    except UserFileError as error:
        assert '\n' not in str(error)
    profile = tmp_path / 'w.yaml'
    column = rng.choice(['altitude_m', 'east_mps', 'north_mps'])
    rows = {'altitude_m': '10', 'east_mps': '1', 'north_mps': '2', column: value}
    profile.write_text('- {altitude_m: 0, east_mps: 0, north_mps: 0}\n- {' + ', '.join(
        f'{k}: {v}' for k, v in rows.items()) + '}\n', encoding='utf-8')
    try:
        read_profile_rows(profile)
    except WindFileError as error:
        assert '\n' not in str(error) and str(profile) in str(error)
    spread = tmp_path / 'd.yaml'
    spread.write_text(f'filling_time: {{distribution: normal, sigma: {value}}}\n'
                      f'cargo_mass: {value}\n', encoding='utf-8')
    with pytest.raises(dispersions.DispersionError) as refused:
        dispersions.load(spread)
    assert '\n' not in str(refused.value)
    params = tmp_path / 'p.yaml'
    params.write_text(f'case: 1\nfilling_time: {value}\n', encoding='utf-8')
    try:
        scans.load_params(params)  # ('!!int 1_0' is ten)
    except scans.ScanError as error:
        assert '\n' not in str(error)
