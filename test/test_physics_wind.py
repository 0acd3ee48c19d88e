"""Wind models: constant, profile, boundary layer, Dryden turbulence, 1-cosine gust, sums."""

from para2body_ros.physics import InvalidConfigError
from para2body_ros.physics.wind import CALM, CompositeWind, ConstantWind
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
