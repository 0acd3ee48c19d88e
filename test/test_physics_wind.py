"""Wind models: constant, profile, boundary layer, Dryden turbulence, 1-cosine gust, sums."""

import math
import subprocess
import sys

from helpers.kernel_step import wind_velocities
import numpy as np
from para2body_ros.physics import InvalidConfigError
from para2body_ros.physics.units import FT
from para2body_ros.physics.wind import (
    BoundaryLayerWind,
    build_wind,
    CALM,
    CompositeWind,
    ConstantWind,
    DiscreteGust,
    dryden_autocorrelation,
    dryden_parameters,
    dryden_psd,
    DrydenTurbulence,
    KNOT,
    make_turbulence,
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
    crlf, cr = tmp_path / 'crlf.csv', tmp_path / 'cr.csv'
    crlf.write_bytes(components.read_bytes().replace(b'\n', b'\r\n'))
    cr.write_bytes(components.read_bytes().replace(b'\n', b'\r'))
    winds = [ProfileWind.from_file(p) for p in (components, polar, listed, nested, crlf, cr)]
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
    ('negative.csv', 'altitude_m,speed_mps,from_deg\n0,-3,90\n', 'line 2',
     r'speed_mps = -3.0 is out of range: accepted \[0, 100\] m/s'),
    ('gale.csv', 'altitude_m,east_mps,north_mps\n0,1,1\n10,2,-101\n', 'line 3',
     r'north_mps = -101.0 is out of range: accepted \[-100, 100\] m/s'),
    ('deep.csv', 'altitude_m,east_mps,north_mps\n-1e5,1,1\n-100001,2,2\n', 'line 3',
     r'altitude_m = -100001.0 is out of range: accepted \[-100000, 100000\] m'),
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


def test_dryden_low_altitude_scales_and_intensities_by_hand():
    w20 = 30.0 * KNOT  # moderate
    L_u, L_v, L_w, s_u, s_v, s_w = dryden_parameters(100.0 * FT, w20)
    # h = 100 ft: 0.177 + 0.0823 = 0.2593; 0.2593^1.2 = 0.1979534, 0.2593^0.4 = 0.5828020.
    assert L_w == pytest.approx(100.0 * FT)
    assert L_u == L_v == pytest.approx(100.0 / 0.1979534 * FT, rel=1e-5)
    assert s_w == pytest.approx(3.0 * KNOT)  # 0.1 W20 = 3 kt = 1.5433 m/s
    assert s_u == s_v == pytest.approx(3.0 * KNOT / 0.5828020, rel=1e-5)
    # At 1000 ft the low-altitude model is isotropic: L = 1000 ft, sigma = 0.1 W20.
    assert dryden_parameters(1000.0 * FT, w20) == pytest.approx(
        (304.8, 304.8, 304.8, 3 * KNOT, 3 * KNOT, 3 * KNOT), rel=1e-12)
    # Below 10 ft the values at 10 ft (L_w = h would vanish at the ground).
    assert dryden_parameters(0.0, w20) == dryden_parameters(10.0 * FT, w20)
    assert dryden_parameters(-5.0, w20) == dryden_parameters(1.0, w20)


def test_dryden_medium_altitude_and_the_transition():
    # Above 2000 ft: L = 1750 ft, sigma from MIL-F-8785C Figure 7 (3750 ft: 10.6 ft/s moderate,
    # 7.4 light, 23.0 severe), whatever W20.
    for level, sigma_ftps in (('light', 7.4), ('moderate', 10.6), ('severe', 23.0)):
        assert dryden_parameters(3750.0 * FT, 1.0, level) == pytest.approx(
            (1750 * FT,) * 3 + (sigma_ftps * FT,) * 3, rel=1e-12)
    # 1500 ft: halfway between the low-altitude values at 1000 ft and those at 2000 ft (L =
    # 1750 ft; sigma 9.6 + (2000 - 1750) / 2000 * (10.6 - 9.6) = 9.725 ft/s).
    w20 = 30.0 * KNOT
    mid = dryden_parameters(1500.0 * FT, w20, 'moderate')
    assert mid[:3] == pytest.approx((1375.0 * FT,) * 3, rel=1e-12)
    assert mid[3:] == pytest.approx(((3.0 * KNOT + 9.725 * FT) / 2.0,) * 3, rel=1e-12)
    low_side = dryden_parameters(1000.0 * FT - 1e-9, w20)
    high_side = dryden_parameters(1000.0 * FT + 1e-9, w20)
    assert high_side == pytest.approx(low_side, rel=1e-9)  # continuous at 1000 ft


def test_dryden_analytic_model_is_self_consistent():
    # Each one-sided PSD integrates to 1 (unit variance) and is (2/pi) times the cosine
    # transform of its autocorrelation; the lateral autocorrelation crosses zero at 2T.
    T = 0.7
    omega = np.concatenate([[0.0], np.geomspace(1e-6, 1e5, 200_001)])
    tau = np.linspace(0.0, 60.0 * T, 600_001)
    for kind, tail in (('longitudinal', 2.0), ('lateral', 3.0)):
        psd = np.array([dryden_psd(kind, w, T) for w in omega])
        total = np.trapezoid(psd, omega) + tail / (math.pi * T * omega[-1])  # 1/omega^2 tail
        assert total == pytest.approx(1.0, abs=1e-6)
        rho = np.array([dryden_autocorrelation(kind, x, T) for x in tau[::100]])
        rho = np.interp(tau, tau[::100], rho)
        for w in (0.0, 0.5, 1.0 / T, 4.0):
            transform = 2.0 / math.pi * np.trapezoid(rho * np.cos(w * tau), tau)
            assert transform == pytest.approx(dryden_psd(kind, w, T), rel=1e-4)
    assert dryden_autocorrelation('lateral', 2 * T, T) == 0.0
    assert dryden_autocorrelation('longitudinal', T, T) == pytest.approx(math.exp(-1.0))


def _welch(x, dt, segment):
    """Return (frequencies in Hz, one-sided PSD) by Welch's method: Hann, 50 % overlap."""
    window = np.hanning(segment)
    step = segment // 2
    starts = range(0, len(x) - segment + 1, step)
    spectra = [np.abs(np.fft.rfft(window * (x[s:s + segment] - x.mean()))) ** 2
               for s in starts]
    psd = 2.0 * dt * np.mean(spectra, axis=0) / np.sum(window**2)
    return np.fft.rfftfreq(segment, dt), psd


def test_dryden_variance_autocorrelation_and_spectrum_match_the_model():
    # Unit-variance grid histories with time scales T = L / V = 0.1 s (L = 1000 ft at the
    # reference altitude 1000 ft, V chosen for short records), 400 000 samples of 20 ms.
    dt = 0.02
    gusts = DrydenTurbulence('moderate', 2024, reference_altitude_m=304.8,
                             reference_speed_mps=3048.0, sample_period_s=dt)
    assert gusts.time_scales_s == pytest.approx((0.1, 0.1, 0.1))
    count = 400_000
    record = count * dt
    series = gusts.grid(count)
    for kind, x, T in zip(('longitudinal', 'lateral', 'vertical'), series,
                          gusts.time_scales_s):
        # Standard error of a sample variance over a record of length R: sqrt(2 I / R), with
        # I = integral of rho(tau)^2 over all lags (T for u, 0.625 T for v and w): tolerance
        # five standard errors (0.5 % and 0.4 % here).
        integral = T if kind == 'longitudinal' else 0.625 * T
        standard_error = math.sqrt(2.0 * integral / record)
        assert abs(np.mean(x)) < 5.0 * math.sqrt(2.0 * T / record)
        assert np.var(x) == pytest.approx(1.0, abs=5.0 * standard_error)
        for lag_s in (0.5 * T, T, 2.0 * T, 3.0 * T):
            k = round(lag_s / dt)
            sample = float(np.mean(x[:-k] * x[k:]))
            expected = dryden_autocorrelation(kind, k * dt, T)
            assert sample == pytest.approx(expected, abs=5.0 * math.sqrt(2.0 * T / record))
        # Welch PSD against the analytic Dryden PSD (one-sided, per Hz: 2 pi Phi(2 pi f)) in
        # five 0.5 Hz bands from 0.25 Hz to 2.75 Hz, around the corner 1/(2 pi T) = 1.6 Hz
        # (aliasing below 0.5 % there). Each band average has a relative standard error of
        # about 2 % (measured over 12 seeds): tolerance 8 %, four standard errors.
        f, psd = _welch(x, dt, 1024)
        edges = np.linspace(0.25, 2.75, 6)
        for lo, hi in zip(edges, edges[1:]):
            band = (f >= lo) & (f < hi)
            model = np.mean([2.0 * math.pi * dryden_psd(kind, 2.0 * math.pi * fi, T)
                             for fi in f[band]])
            assert np.mean(psd[band]) / model == pytest.approx(1.0, abs=0.08), (kind, lo)
    # The three components are independent.
    u, v, w = series
    for a, b in ((u, v), (u, w), (v, w)):
        assert abs(np.mean(a * b)) < 5.0 * math.sqrt(2.0 * 0.1 / record)


def test_same_seed_same_gusts_at_1ms_and_10ms():
    def history(step_s, seconds=30.0, first=None):
        gusts = DrydenTurbulence('severe', 42)
        if first is not None:
            gusts.velocity(100.0, first)  # generate far ahead first: must not matter
        n = round(seconds / step_s)
        return np.array([gusts.velocity(300.0 - 5.0 * i * step_s, i * step_s)
                         for i in range(n + 1)])
    fine, coarse = history(1e-3), history(1e-2)
    assert np.max(np.abs(fine[::10] - coarse)) < 1e-9
    assert np.max(np.abs(coarse)) > 0.5  # severe: a real gust history, not zeros
    assert np.array_equal(history(1e-2, first=500.0), coarse)
    # Between grid samples the gust is the linear interpolation of the grid.
    gusts = DrydenTurbulence('light', 3)
    u, v, w = gusts.grid(10)
    t = 3.3 * gusts.sample_period_s
    assert gusts.unit_gusts(t) == pytest.approx(
        (0.7 * u[3] + 0.3 * u[4], 0.7 * v[3] + 0.3 * v[4], 0.7 * w[3] + 0.3 * w[4]), abs=1e-12)
    assert gusts.unit_gusts(-1.0) == (u[0], v[0], w[0])


def test_different_seeds_differ_and_seeds_are_reproducible():
    a = DrydenTurbulence('moderate', 1).grid(5000)
    b = DrydenTurbulence('moderate', 2).grid(5000)
    again = DrydenTurbulence('moderate', 1, block_size=333).grid(5000)
    for x, y, z in zip(a, b, again):
        assert np.max(np.abs(x - y)) > 0.5
        assert np.array_equal(x, z)  # independent of the block size too


def test_turbulence_is_scaled_by_the_intensities_at_the_query_altitude_and_rotated():
    gusts = DrydenTurbulence('moderate', 5, axis_yaw_rad=math.pi / 2)  # u toward the north
    t = 12.345
    u, v, w = gusts.unit_gusts(t)
    for altitude in (5.0, 60.0, 250.0, 450.0, 2000.0):
        s_u, s_v, s_w = dryden_parameters(altitude, 30.0 * KNOT, 'moderate')[3:]
        east, north, up = gusts.velocity(altitude, t)
        assert east == pytest.approx(-s_v * v, abs=1e-12)
        assert north == pytest.approx(s_u * u, abs=1e-12)
        assert up == pytest.approx(s_w * w, abs=1e-12)
    assert gusts.mean_velocity(100.0) == (0.0, 0.0, 0.0) and not gusts.steady
    custom = DrydenTurbulence('light', 5, w20_mps=2.0)
    assert custom.velocity(30.0, 1.0)[2] == pytest.approx(0.2 * custom.unit_gusts(1.0)[2])


def test_turbulence_levels_and_bad_options():
    assert make_turbulence('none', 3) is CALM
    assert make_turbulence('light', 3).w20_mps == pytest.approx(15.0 * KNOT)
    assert make_turbulence('severe', 3).w20_mps == pytest.approx(45.0 * 1852.0 / 3600.0)
    with pytest.raises(InvalidConfigError,
                       match="turbulence = 'stormy'.*'light', 'moderate', 'severe'"):
        make_turbulence('stormy')
    assert DrydenTurbulence('light', np.int64(3)).seed == 3
    for bad in (-1, 1.5, True, 'x', None):
        with pytest.raises(InvalidConfigError, match='turbulence_seed'):
            DrydenTurbulence('light', bad)
    with pytest.raises(InvalidConfigError, match='reference_speed'):
        DrydenTurbulence('light', reference_speed_mps=0.0)
    with pytest.raises(InvalidConfigError, match='sample_period'):
        DrydenTurbulence('light', sample_period_s=0.0)


def test_ramp_gust_shape_and_timing():
    gust = DiscreteGust(4.0, -2.0, 1.0, start_s=10.0, rise_s=2.0)
    assert gust.velocity(0.0, 9.999) == (0.0, 0.0, 0.0)
    assert gust.velocity(0.0, 10.0) == (0.0, 0.0, 0.0)
    assert gust.factor(10.0 + 2.0 / 3.0) == pytest.approx(0.25)  # (1 - cos(pi/3)) / 2
    assert gust.factor(11.0) == pytest.approx(0.5)
    assert gust.velocity(500.0, 11.0) == pytest.approx((2.0, -1.0, 0.5))
    assert gust.velocity(0.0, 12.0) == (4.0, -2.0, 1.0)  # peak at start + rise ...
    assert gust.velocity(0.0, 1e4) == (4.0, -2.0, 1.0)  # ... then held
    ts = np.linspace(10.0, 12.0, 201)
    assert np.all(np.diff([gust.factor(t) for t in ts]) > 0.0)
    assert gust.mean_velocity(10.0) == (0.0, 0.0, 0.0) and not gust.steady


def test_pulse_gust_rises_and_falls_back():
    gust = DiscreteGust(0.0, 6.0, start_s=1.0, rise_s=0.5, shape='pulse')
    assert gust.factor(1.0) == 0.0
    assert gust.factor(1.5) == pytest.approx(1.0)  # peak at start + rise
    assert gust.factor(1.25) == pytest.approx(0.5)
    assert gust.factor(1.75) == pytest.approx(0.5)  # symmetric
    assert gust.factor(2.0) == 0.0 and gust.velocity(0.0, 7.0) == (0.0, 0.0, 0.0)
    assert gust.velocity(0.0, 1.5) == pytest.approx((0.0, 6.0, 0.0))
    for tau in (0.1, 0.2, 0.37):
        assert gust.factor(1.0 + tau) == pytest.approx(gust.factor(2.0 - tau), abs=1e-12)
    with pytest.raises(InvalidConfigError, match='gust_rise'):
        DiscreteGust(1.0, 0.0, start_s=0.0, rise_s=0.0)
    with pytest.raises(InvalidConfigError, match='gust_shape'):
        DiscreteGust(1.0, 0.0, start_s=0.0, rise_s=1.0, shape='step')


def test_composite_of_every_model_sums_them():
    profile = ProfileWind(PROFILE)
    layer = BoundaryLayerWind(1.0, 1.0, 10.0, exponent=0.2)
    turbulence = DrydenTurbulence('moderate', 9)
    gust = DiscreteGust(0.0, 0.0, -3.0, start_s=2.0, rise_s=1.0, shape='pulse')
    total = profile + layer + turbulence + gust + ConstantWind(0.5, 0.0)
    assert len(total.parts) == 5 and not total.steady
    for altitude, t in ((50.0, 0.0), (120.0, 2.5), (400.0, 17.0)):
        parts = [p.velocity(altitude, t) for p in total.parts]
        expected = tuple(sum(c) for c in zip(*parts))
        assert total.velocity(altitude, t) == pytest.approx(expected, abs=1e-12)
        mean = tuple(a + b + c for a, b, c in zip(profile.mean_velocity(altitude),
                                                  layer.mean_velocity(altitude),
                                                  (0.5, 0.0, 0.0)))
        assert total.mean_velocity(altitude) == pytest.approx(mean, abs=1e-12)
    assert (profile + layer).steady


def test_build_wind_composes_the_simple_settings(tmp_path):
    assert build_wind() is CALM
    assert build_wind(3.0, -4.0).velocity(0.0, 1.0) == (3.0, -4.0, 0.0)
    sheared = build_wind(3.0, 4.0, reference_height_m=10.0, shear_exponent=0.25)
    assert sheared.velocity(160.0, 0.0) == pytest.approx((6.0, 8.0, 0.0))  # 16^0.25 = 2
    path = tmp_path / 'profile.csv'
    path.write_text('altitude_m,speed_mps,from_deg\n0,2,270\n1000,12,270\n')
    profiled = build_wind(0.0, 1.0, profile_file=str(path))
    assert profiled.velocity(500.0, 0.0) == pytest.approx((7.0, 1.0, 0.0))
    assert build_wind(profile_file=path).velocity(500.0, 0.0) == pytest.approx((7.0, 0.0, 0.0))
    gusty = build_wind(0.0, 5.0, turbulence='light', turbulence_seed=4)
    turbulence = gusty.parts[-1]
    assert isinstance(turbulence, DrydenTurbulence) and turbulence.seed == 4
    assert turbulence.axis_yaw_rad == pytest.approx(math.pi / 2)  # along the mean wind
    assert gusty.mean_velocity(100.0) == (0.0, 5.0, 0.0)
    assert gusty.velocity(100.0, 3.0) == pytest.approx(
        tuple(a + b for a, b in zip((0.0, 5.0, 0.0), turbulence.velocity(100.0, 3.0))))
    assert build_wind(turbulence='severe').axis_yaw_rad == 0.0  # calm: u toward east
    with pytest.raises(InvalidConfigError, match="turbulence = 'gale'.*'none'"):
        build_wind(turbulence='gale')
    with pytest.raises(WindFileError, match='cannot read it'):
        build_wind(profile_file=str(tmp_path / 'missing.yaml'))


def test_wind_and_atmosphere_import_no_ros():
    code = ('import sys; import para2body_ros.physics.wind, para2body_ros.physics.atmosphere; '
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'rosidl_runtime_py', 'std_msgs', 'geometry_msgs')]; "
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_non_finite_queries_give_non_finite_or_held_values_never_an_exception():
    gusts = DrydenTurbulence('light', 1)
    for t in (math.nan, math.inf):
        assert all(math.isnan(c) for c in gusts.velocity(100.0, t))
    assert gusts.velocity(math.nan, 1.0) == gusts.velocity(0.0, 1.0)  # the 10 ft values
    assert ProfileWind(PROFILE).velocity(math.nan, 0.0) == (10.0, 0.0, 0.0)
    assert math.isnan(BoundaryLayerWind(1.0, 0.0).velocity(math.nan, 0.0)[0])


def test_the_kernel_evaluates_every_model_as_velocity_does():
    # The kernel's wind inside the step: the same numbers as velocity(), bit for bit.
    rng = np.random.default_rng(8)
    altitudes = rng.uniform(-50.0, 1500.0, 200)
    times = rng.uniform(-1.0, 120.0, 200)
    models = [
        CALM, ConstantWind(1.0, -2.0, 0.25), ProfileWind(PROFILE),
        BoundaryLayerWind(3.0, 1.0, 10.0, exponent=0.2, ceiling_m=800.0),
        BoundaryLayerWind(-2.0, 4.0, 10.0, roughness_length_m=0.1),
        DrydenTurbulence('severe', 11, axis_yaw_rad=0.7),
        DiscreteGust(1.0, 2.0, -0.5, start_s=30.0, rise_s=10.0),
        DiscreteGust(0.0, 3.0, start_s=60.0, rise_s=5.0, shape='pulse'),
    ]
    models.append(CompositeWind(models[1:]))
    for model in models:
        compiled = wind_velocities(model, altitudes, times)
        scalar = [model.velocity(h, t) for h, t in zip(altitudes, times)]
        assert [tuple(row) for row in compiled.tolist()] == scalar, model
