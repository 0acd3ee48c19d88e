"""Atmosphere models: the report's constant density and the US Standard Atmosphere 1976."""

import math

from helpers.kernel_step import standard_states
import numpy as np
from para2body_ros.physics import InvalidConfigError, table1
from para2body_ros.physics.atmosphere import (
    ConstantDensity,
    geopotential_height,
    StandardAtmosphere,
)
from para2body_ros.physics.units import RHO_REPORT
import pytest


def test_constant_density_defaults_to_the_report_and_ignores_altitude():
    atmosphere = ConstantDensity()
    assert atmosphere.rho == RHO_REPORT == table1.case(1).air_density
    assert atmosphere.density(0.0) == atmosphere.density(5000.0) == RHO_REPORT
    assert ConstantDensity(1.0).density(123.0) == 1.0


@pytest.mark.parametrize('rho', [0.0, -1.0, math.nan, math.inf, 11.0])
def test_constant_density_rejects_bad_values(rho):
    with pytest.raises(InvalidConfigError, match='air_density'):
        ConstantDensity(rho)


# US Standard Atmosphere 1976 (NOAA-S/T 76-1562), Table I, geometric altitude: density, 4
# significant figures, as the issue lists them (1.225, 1.1117, 0.9093), plus further rows.
@pytest.mark.parametrize('z_m, rho', [
    (0.0, 1.2250),
    (1000.0, 1.1117),
    (2000.0, 1.0066),
    (3000.0, 0.90925),
    (5000.0, 0.73643),
    (10000.0, 0.41351),
    (15000.0, 0.19476),
    (20000.0, 0.088910),
    (-1000.0, 1.3470),
])
def test_standard_atmosphere_density_matches_the_published_table(z_m, rho):
    assert StandardAtmosphere().density(z_m) == pytest.approx(rho, rel=2e-4)


def test_standard_atmosphere_tropopause_temperature_and_pressure():
    atmosphere = StandardAtmosphere()
    # At 11 km geopotential (11 019 m geometric) the troposphere ends at 216.65 K, 22 632 Pa.
    z_tropopause = 11000.0 * 6356766.0 / (6356766.0 - 11000.0)
    T, p, _ = atmosphere.state(z_tropopause)
    assert T == pytest.approx(216.65, abs=1e-9)
    assert p == pytest.approx(22632.06, rel=2e-6)
    # The published 11 000 m geometric row: 216.774 K, 22 699.9 Pa, 0.36480 kg/m^3.
    T, p, rho = atmosphere.state(11000.0)
    assert T == pytest.approx(216.774, abs=1e-3)
    assert p == pytest.approx(22699.9, rel=1e-5)
    assert rho == pytest.approx(0.36480, rel=1e-4)
    assert atmosphere.temperature(0.0) == 288.15 and atmosphere.pressure(0.0) == 101325.0
    # Isothermal above the tropopause to 20 km geopotential.
    assert atmosphere.temperature(15000.0) == pytest.approx(216.65, abs=1e-9)
    # Stratosphere layers: 20 km geopotential is 5474.89 Pa, 32 km 868.019 Pa (Table 4).
    assert atmosphere.pressure(20000.0 * 6356766.0 / (6356766.0 - 20000.0)) == pytest.approx(
        5474.889, rel=1e-6)
    assert atmosphere.pressure(32000.0 * 6356766.0 / (6356766.0 - 32000.0)) == pytest.approx(
        868.0187, rel=1e-6)


def test_geopotential_height():
    assert geopotential_height(0.0) == 0.0
    assert geopotential_height(1000.0) == pytest.approx(999.8427, abs=1e-4)
    assert geopotential_height(20000.0) == pytest.approx(19937.27, abs=1e-2)


def test_drop_zone_elevation_shifts_the_profile():
    high = StandardAtmosphere(elevation_m=1500.0)
    sea = StandardAtmosphere()
    for altitude in (0.0, 250.0, 1234.5, 8000.0):
        assert high.density(altitude) == sea.density(altitude + 1500.0)
    assert high.density(0.0) == pytest.approx(1.0581, rel=2e-4)  # the 1500 m row


def test_density_decreases_monotonically_and_is_continuous_at_layer_bases():
    atmosphere = StandardAtmosphere()
    zs = [float(z) for z in range(-5000, 86000, 37)]
    rhos = [atmosphere.density(z) for z in zs]
    assert all(b < a for a, b in zip(rhos, rhos[1:]))
    for H in (11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0):
        z = H * 6356766.0 / (6356766.0 - H)
        below, above = atmosphere.density(z - 1e-6), atmosphere.density(z + 1e-6)
        assert above == pytest.approx(below, rel=1e-9)


@pytest.mark.parametrize('elevation', [math.nan, -6000.0, 90000.0, math.inf])
def test_bad_elevation_is_rejected(elevation):
    with pytest.raises(InvalidConfigError, match='drop_zone_elevation'):
        StandardAtmosphere(elevation)


def test_query_outside_the_standard_raises_a_clear_error():
    with pytest.raises(InvalidConfigError, match='US Standard Atmosphere 1976'):
        StandardAtmosphere(1000.0).density(-7000.0)
    with pytest.raises(InvalidConfigError, match='mean sea level'):
        StandardAtmosphere().density(90000.0)


def test_nan_altitude_gives_nan_not_an_exception():
    assert all(math.isnan(v) for v in StandardAtmosphere(100.0).state(math.nan))


def test_the_kernel_computes_the_standard_atmosphere_as_the_model_does():
    """The compiled kernel's density is StandardAtmosphere's, bit for bit (one source)."""
    altitudes = np.linspace(-400.0, 30000.0, 3000)
    atmosphere = StandardAtmosphere(350.0)
    compiled = standard_states(altitudes + 350.0)
    assert [tuple(row) for row in compiled.tolist()] == [atmosphere.state(float(a))
                                                         for a in altitudes]
    T, p, _ = standard_states(np.array([0.0, 11000.0 * 6356766.0 / (6356766.0 - 11000.0)])).T
    assert T.tolist() == pytest.approx([288.15, 216.65]) and p[0] == 101325.0
    assert np.isnan(standard_states(np.array([1e5, -6000.0, math.nan]))).all()
