"""A reefing cut after release in the spatial batch engine equals the single-case core's."""

import numpy as np
from para2body_ros.physics import EventKind, spatial_batch, SpatialSimulator, table1
from para2body_ros.physics.wind import ConstantWind
import pytest

DT = 0.02
ALTITUDE = 300.0


def _single(config, delay_steps, wind):
    sim = SpatialSimulator(config, release_altitude=ALTITUDE, wind=wind, released=False)
    sim.release()
    for _ in range(delay_steps):
        sim.step(DT)
    sim.reefing_cut()
    equilibrium = None
    while sim.touchdown is None:
        for event in sim.step(DT):
            if event.kind is EventKind.EQUILIBRIUM:
                equilibrium = event.t
    return sim, equilibrium


def test_a_delayed_cut_flies_as_the_single_case_core_does():
    config = table1.case(1)
    wind = ConstantWind(3.0, -2.0)
    delays = [0.0, 0.5, 2.0, 3.01]  # 3.01 s rounds to 150 steps (3.0 s)
    result = spatial_batch.run([config] * 4, DT, winds=wind, release_altitudes=ALTITUDE,
                               cut_delays=delays, t_end=120.0)
    assert (result.status == 0).all()
    for i, delay in enumerate(delays):
        sim, t_eq = _single(config, round(delay / DT), wind)
        assert result.landing_time[i] == pytest.approx(sim.touchdown.time_of_fall, rel=1e-9)
        assert result.landing_point[:, i] == pytest.approx(sim.touchdown.point, rel=1e-9)
        if t_eq is None:
            assert np.isnan(result.t_eq[i])
        else:
            assert result.t_eq[i] == pytest.approx(t_eq, rel=1e-9)
    # A later cut: the reefed canopy falls faster for longer, so the drop lands sooner.
    assert result.landing_time[3] < result.landing_time[0]


def test_a_negative_cut_delay_is_refused():
    with pytest.raises(ValueError, match='cut delay'):
        spatial_batch.run([table1.case(1)], DT, cut_delays=-1.0)
