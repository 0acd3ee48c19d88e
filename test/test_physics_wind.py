"""Wind models: constant, profile, boundary layer, Dryden turbulence, 1-cosine gust, sums."""

import math

from para2body_ros.physics import InvalidConfigError
from para2body_ros.physics.wind import (
    BoundaryLayerWind,
    CALM,
    CompositeWind,
    ConstantWind,
    ProfileWind,
    wind_from_direction,
    WindFileError,
)
import pytest


def test_calm_and_constant_wind():
    assert CALM.velocity(100.0, 3.0) == (0.0, 0.0, 0.0)
    wind = ConstantWind(3.0, -4.0)
    assert wind.velocity(0.0, 0.0) == wind.velocity(5000.0, 1e4) == (3.0, -4.0, 0.0)
    assert wind.mean_velocity(12.0) == (3.0, -4.0, 0.0)
    assert ConstantWind(1.0, 2.0, up=-0.5).velocity(1.0, 1.0) == (1.0, 2.0, -0.5)
    assert wind.steady


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), 'x', None])
def test_constant_wind_rejects_non_finite_components(bad):
    with pytest.raises(InvalidConfigError, match='wind_east'):
        ConstantWind(bad, 0.0)


def test_composition_sums_the_parts():
    a, b = ConstantWind(1.0, 2.0, 0.5), ConstantWind(-4.0, 0.25)
    total = a + b
    assert isinstance(total, CompositeWind)
    assert total.velocity(10.0, 2.0) == (-3.0, 2.25, 0.5)
    assert total.mean_velocity(10.0) == (-3.0, 2.25, 0.5)
    assert len((total + CALM).parts) == 3  # flattened
    assert sum([a, b]).velocity(0.0, 0.0) == (-3.0, 2.25, 0.5)
    with pytest.raises(TypeError):
        CompositeWind([a, 3.0])


# A veering, strengthening profile: rows at 0, 100, 300 and 1000 m.
PROFILE = [(0.0, 2.0, 0.0), (100.0, 4.0, -2.0), (300.0, 8.0, -6.0), (1000.0, 10.0, 0.0)]


def test_profile_interpolates_linearly_between_rows_and_holds_outside():
    wind = ProfileWind(PROFILE)
    for altitude, east, north in PROFILE:  # at the rows
        assert wind.velocity(altitude, 0.0) == (east, north, 0.0)
    assert wind.velocity(50.0, 7.0) == pytest.approx((3.0, -1.0, 0.0), abs=1e-15)
    assert wind.velocity(250.0, 0.0) == pytest.approx((7.0, -5.0, 0.0), abs=1e-15)
    assert wind.velocity(650.0, 0.0) == pytest.approx((9.0, -3.0, 0.0), abs=1e-15)
    assert wind.velocity(-20.0, 0.0) == (2.0, 0.0, 0.0)  # below the table: first row
    assert wind.velocity(5000.0, 0.0) == (10.0, 0.0, 0.0)  # above: last row
    assert wind.mean_velocity(250.0) == wind.velocity(250.0, 99.0)
    assert ProfileWind([(10.0, 1.0, 2.0)]).velocity(500.0, 0.0) == (1.0, 2.0, 0.0)


def test_from_deg_is_where_the_wind_blows_from():
    assert wind_from_direction(10.0, 270.0) == pytest.approx((10.0, 0.0), abs=1e-12)  # west
    assert wind_from_direction(10.0, 0.0) == pytest.approx((0.0, -10.0), abs=1e-12)  # north
    assert wind_from_direction(10.0, 90.0) == pytest.approx((-10.0, 0.0), abs=1e-12)  # east
    east, north = wind_from_direction(5.0, 225.0)  # south-west wind: toward the north-east
    assert east == pytest.approx(5.0 / math.sqrt(2.0)) and north == pytest.approx(east)


def _polar(rows):
    """Express (altitude, east, north) rows as (altitude, speed, from_deg)."""
    out = []
    for altitude, east, north in rows:
        speed = math.hypot(east, north)
        out.append((altitude, speed, math.degrees(math.atan2(-east, -north)) % 360.0))
    return out


def test_csv_and_yaml_in_both_forms_give_the_same_wind(tmp_path):
    components = tmp_path / 'components.csv'
    components.write_text('# sounding, converted\naltitude_m,east_mps,north_mps\n' + ''.join(
        f'{a!r},{e!r},{n!r}\n' for a, e, n in PROFILE) + '\n')
    polar = tmp_path / 'polar.csv'
    polar.write_text('from_deg, altitude_m, speed_mps, temperature_c\n' + ''.join(
        f'{d!r},{a!r},{s!r},15\n' for a, s, d in _polar(PROFILE)))
    listed = tmp_path / 'listed.yaml'
    listed.write_text(''.join(f'- {{altitude_m: {a!r}, east_mps: {e!r}, north_mps: {n!r}}}\n'
                              for a, e, n in PROFILE))
    nested = tmp_path / 'nested.yml'
    nested.write_text('rows:\n' + ''.join(
        f'  - altitude_m: {a!r}\n    speed_mps: {s!r}\n    from_deg: {d!r}\n'
        for a, s, d in _polar(PROFILE)))
    winds = [ProfileWind.from_file(p) for p in (components, polar, listed, nested)]
    for altitude in (-5.0, 0.0, 33.3, 100.0, 299.0, 777.0, 1e4):
        reference = ProfileWind(PROFILE).velocity(altitude, 0.0)
        for wind in winds:
            assert wind.velocity(altitude, 0.0) == pytest.approx(reference, abs=1e-12)
    assert ProfileWind.from_speed_direction(_polar(PROFILE)).velocity(650.0, 0.0) == \
        pytest.approx((9.0, -3.0, 0.0), abs=1e-12)


@pytest.mark.parametrize('name, content, where, says', [
    ('unsorted.csv', 'altitude_m,east_mps,north_mps\n0,1,1\n200,2,2\n100,3,3\n', 'line 4',
     'not above the previous row'),
    ('duplicate.csv', 'altitude_m,east_mps,north_mps\n0,1,1\n0,2,2\n', 'line 3',
     'strictly increasing'),
    ('word.csv', 'altitude_m,east_mps,north_mps\n0,1,1\n10,fast,2\n', 'line 3',
     "east_mps = 'fast' is not a number"),
    ('nan.csv', 'altitude_m,speed_mps,from_deg\n0,nan,1\n', 'line 2', 'not finite'),
    ('short.csv', 'altitude_m,east_mps,north_mps\n0,1,1\n10,2\n', 'line 3', '2 fields'),
    ('missing.csv', 'altitude_m,east_mps\n0,1\n', 'line 1', 'accepted columns'),
    ('negative.csv', 'altitude_m,speed_mps,from_deg\n0,-3,90\n', 'line 2', 'negative'),
    ('empty.csv', '', '', 'no header'),
    ('header_only.csv', 'altitude_m,east_mps,north_mps\n', '', 'no data rows'),
    ('both.csv', 'altitude_m,east_mps,north_mps,speed_mps,from_deg\n', 'line 1', 'not both'),
    ('unsorted.yaml', '- {altitude_m: 5, east_mps: 1, north_mps: 0}\n'
     '- {altitude_m: 1, east_mps: 1, north_mps: 0}\n', 'row 2', 'not above'),
    ('scalar.yaml', '- 3\n', 'row 1', 'not a mapping'),
    ('text.yaml', 'hello\n', '', 'accepted a YAML list'),
    ('bool.yaml', '- {altitude_m: 0, east_mps: true, north_mps: 0}\n', 'row 1',
     'east_mps = True is not a number'),
    ('missing.yaml', '- {altitude_m: 0, speed_mps: 3}\n', 'row 1', 'accepted columns'),
    ('empty.yaml', '', '', 'no data rows'),
    ('broken.yaml', '- {altitude_m: 0,\n  east_mps: [\n', 'line 3', 'not valid YAML'),
    ('profile.txt', 'altitude_m,east_mps,north_mps\n0,1,1\n', '', 'unknown file type'),
])
def test_bad_profile_files_name_the_file_and_row(tmp_path, name, content, where, says):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(WindFileError, match=says) as caught:
        ProfileWind.from_file(path)
    message = str(caught.value)
    assert '\n' not in message and str(path) in message
    if where:
        assert f'{path}, {where}:' in message
    assert isinstance(caught.value, InvalidConfigError)


def test_non_utf8_and_unreadable_files(tmp_path):
    path = tmp_path / 'latin1.csv'
    path.write_bytes('altitude_m,east_mps,north_mps\n0,1,1\n# caf\u00e9\n'.encode('latin-1'))
    with pytest.raises(WindFileError, match=r'latin1.csv, line 3: not UTF-8 text \(byte 0xe9\)'):
        ProfileWind.from_file(path)
    with pytest.raises(WindFileError, match='cannot read it'):
        ProfileWind.from_file(tmp_path / 'absent.csv')
    (tmp_path / 'folder.csv').mkdir()
    with pytest.raises(WindFileError, match='folder.csv: cannot read it'):
        ProfileWind.from_file(tmp_path / 'folder.csv')
    (tmp_path / 'bom.csv').write_bytes(b'\xef\xbb\xbfaltitude_m,east_mps,north_mps\n0,1,2\n')
    assert ProfileWind.from_file(tmp_path / 'bom.csv').velocity(0.0, 0.0) == (1.0, 2.0, 0.0)


def test_profile_constructor_checks_rows():
    with pytest.raises(InvalidConfigError, match='row 2 altitude_m'):
        ProfileWind([(10.0, 0.0, 0.0), (5.0, 0.0, 0.0)])
    with pytest.raises(InvalidConfigError, match='at least one row'):
        ProfileWind([])
    with pytest.raises(InvalidConfigError, match='row 1 north_mps'):
        ProfileWind([(0.0, 1.0, math.inf)])


def test_power_law_against_hand_computed_values():
    wind = BoundaryLayerWind(6.0, -8.0, 10.0, exponent=0.143)  # 10 m/s at 10 m
    assert wind.velocity(10.0, 0.0) == pytest.approx((6.0, -8.0, 0.0), abs=1e-15)
    # (100/10)^0.143 = 1.389953...; (2/10)^0.143 = 0.794415...
    assert wind.factor(100.0) == pytest.approx(1.3899526, rel=1e-7)
    assert wind.factor(2.0) == pytest.approx(0.7944147, rel=1e-7)
    assert wind.velocity(100.0, 5.0) == pytest.approx((8.3397156, -11.1196208, 0.0), rel=1e-7)
    assert wind.velocity(0.0, 0.0) == (0.0, 0.0, 0.0)
    assert wind.velocity(-3.0, 0.0) == (0.0, 0.0, 0.0)
    assert BoundaryLayerWind(3.0, 0.0).exponent == pytest.approx(1.0 / 7.0)
    flat = BoundaryLayerWind(3.0, 1.0, 6.0, exponent=0.0)  # exponent 0: no shear above ground
    assert flat.velocity(0.5, 0.0) == flat.velocity(3000.0, 0.0) == (3.0, 1.0, 0.0)
    capped = BoundaryLayerWind(0.0, 5.0, 10.0, exponent=0.2, ceiling_m=300.0)
    assert capped.velocity(1000.0, 0.0) == capped.velocity(300.0, 0.0)
    assert capped.velocity(300.0, 0.0)[1] == pytest.approx(5.0 * 30.0**0.2)


def test_log_law_against_hand_computed_values():
    wind = BoundaryLayerWind(0.0, 10.0, 10.0, roughness_length_m=0.03)
    # ln(100/0.03)/ln(10/0.03) = 8.111728/5.809143 = 1.3963726...
    assert wind.factor(100.0) == pytest.approx(1.3963726, rel=1e-7)
    assert wind.factor(1.0) == pytest.approx(math.log(1.0 / 0.03) / math.log(10.0 / 0.03))
    assert wind.velocity(10.0, 0.0) == pytest.approx((0.0, 10.0, 0.0), abs=1e-14)
    assert wind.velocity(0.03, 0.0) == (0.0, 0.0, 0.0)  # zero at z0 ...
    assert wind.velocity(0.01, 0.0) == (0.0, 0.0, 0.0)  # ... and below it, never negative
    assert wind.mean_velocity(100.0) == wind.velocity(100.0, 1.0)


@pytest.mark.parametrize('kwargs, field', [
    ({'reference_height_m': 0.0}, 'wind_reference_height'),
    ({'exponent': -0.1}, 'wind_shear_exponent'),
    ({'exponent': 1.5}, 'wind_shear_exponent'),
    ({'exponent': 0.1, 'roughness_length_m': 0.1}, 'wind_shear_exponent'),
    ({'roughness_length_m': 20.0}, 'wind_roughness_length'),
    ({'roughness_length_m': 0.0}, 'wind_roughness_length'),
    ({'exponent': math.nan}, 'wind_shear_exponent'),
    ({'ceiling_m': -1.0}, 'wind_ceiling'),
])
def test_boundary_layer_rejects_bad_parameters(kwargs, field):
    with pytest.raises(InvalidConfigError, match=field):
        BoundaryLayerWind(1.0, 1.0, **kwargs)
