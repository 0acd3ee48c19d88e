"""Wind ensembles in the spatial batch engine: members equal their single-case runs."""

import math

from helpers.kernel_step import wind_velocities
import numpy as np
from para2body_ros.physics import spatial_batch, SpatialSimulator, table1, wind
from para2body_ros.physics.wind_ensemble import WindEnsemble
import pytest

ROWS = ((0.0, 1.0, 2.0), (80.0, 4.0, -1.0), (200.0, 8.0, 3.0))
DT = 0.05
ALTITUDE = 120.0


def _ensemble(n, seed=0, turbulence=True):
    rng = np.random.default_rng(seed)
    return WindEnsemble(
        rng.normal(0.0, 3.0, n), rng.normal(0.0, 3.0, n),
        shear_exponent=np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.05, 0.3, n)),
        reference_height=rng.uniform(5.0, 20.0, n), profile_rows=ROWS,
        layer_scale=rng.uniform(0.7, 1.3, (3, n)), layer_turn_deg=rng.normal(0.0, 20.0, (3, n)),
        speed_scale=rng.uniform(0.8, 1.2, n), turn_deg=rng.normal(0.0, 10.0, n),
        turbulence=wind.make_turbulence('light', 5) if turbulence else None,
        time_offset=rng.uniform(0.0, 600.0, n))


def test_members_equal_the_wind_models_they_stand_for():
    # No dispersion: a member is build_wind's composition of a boundary layer and a profile.
    n = 3
    ens = WindEnsemble([2.0] * n, [-1.0] * n, shear_exponent=[0.0, 0.14, 0.3],
                       reference_height=[10.0, 10.0, 25.0], profile_rows=ROWS)
    models = [wind.ConstantWind(2.0, -1.0) + wind.ProfileWind(ROWS),
              wind.BoundaryLayerWind(2.0, -1.0, 10.0, exponent=0.14) + wind.ProfileWind(ROWS),
              wind.BoundaryLayerWind(2.0, -1.0, 25.0, exponent=0.3) + wind.ProfileWind(ROWS)]
    heights = np.array([-1.0, 0.0, 3.0, 40.0, 80.0, 150.0, 199.0, 200.0, 900.0])
    for i, model in enumerate(models):
        for h in heights:
            want = model.velocity(float(h), 0.0)
            assert ens.member(i).velocity(float(h), 0.0) == pytest.approx(want, abs=1e-12)
        # The kernel flies the member's own terms: the same numbers as its velocity().
        got = wind_velocities(ens.member(i), heights, np.zeros(heights.size))
        assert [tuple(row) for row in got.tolist()] == [ens.member(i).velocity(float(h), 0.0)
                                                        for h in heights]


def test_the_turn_is_clockwise_and_the_scale_multiplies():
    # A wind toward the east turned 90 deg clockwise blows toward the south (its meteorological
    # direction goes from 270 to 360); the scale multiplies its speed.
    ens = WindEnsemble([5.0], [0.0], turn_deg=[90.0], speed_scale=[2.0])
    east, north, up = ens.member(0).velocity(100.0, 0.0)
    assert (east, north, up) == pytest.approx((0.0, -10.0, 0.0), abs=1e-12)
    layered = WindEnsemble([0.0], [0.0], profile_rows=((0.0, 0.0, 4.0), (100.0, 0.0, 4.0)),
                           layer_scale=[[1.0], [0.5]], layer_turn_deg=[[0.0], [-90.0]])
    # Row 2: 2 m/s toward the north turned 90 deg anticlockwise: toward the west.
    assert layered.member(0).velocity(100.0, 0.0)[:2] == pytest.approx((-2.0, 0.0), abs=1e-12)
    assert layered.member(0).velocity(50.0, 0.0)[:2] == pytest.approx((-1.0, 2.0), abs=1e-12)


def test_batch_members_agree_with_the_single_case_core():
    n = 6
    ens = _ensemble(n)
    config = table1.case(1)
    rng = np.random.default_rng(3)
    headings = list(rng.uniform(0.0, 2.0 * math.pi, n))
    result = spatial_batch.run([config] * n, DT, winds=ens, headings=headings,
                               release_altitudes=ALTITUDE, t_end=120.0)
    assert (result.status == 0).all()
    for i in range(n):
        sim = SpatialSimulator(config, heading=headings[i], release_altitude=ALTITUDE,
                               wind=ens.member(i))
        while sim.touchdown is None:
            sim.step(DT)
        touchdown = sim.touchdown
        # One kernel, the member's own terms in both: the same numbers bit for bit.
        assert result.landing_time[i] == touchdown.time_of_fall
        assert tuple(result.landing_point[:, i]) == touchdown.point
        assert tuple(result.landing_velocity[:, i]) == touchdown.velocity
        assert result.landing_speed[i] == pytest.approx(touchdown.speed, rel=1e-15)
