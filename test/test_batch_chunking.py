"""A scan gives bit-identical numbers however its configurations are split into chunks."""

import dataclasses

import numpy as np
from para2body_ros.physics import batch, spatial_batch, table1, wind
from para2body_ros.physics.atmosphere import StandardAtmosphere
from para2body_ros.physics.units import FT
import pytest

FIELDS = ('status', 't_eq', 't_final', 'steps', 'peak_tension', 'peak_tension_time',
          'theta_max', 'initial_tension', 'probe_t', 'state_eq', 'state_final', 'probe_state')


@pytest.fixture(scope='module')
def scan():
    # Openings that end at many different steps (t_f 1..30 s), short and long lines, both
    # momentum forms: in a chunk, each case shares its precomputed canopy blocks with others.
    base = table1.case(1)
    return [dataclasses.replace(base, line_length=l_ft * FT, filling_time=t_f, momentum_form=form)
            for form in ('paper', 'conservative')
            for l_ft in np.linspace(20.0, 220.0, 12) for t_f in np.linspace(1.0, 30.0, 17)]


def test_one_two_and_five_chunks_are_bit_identical(scan):
    results = {w: batch.run(scan, 0.045, t_end=120.0, probe_time=5.0, workers=w)
               for w in (1, 2, 5)}
    one = results[1]
    assert (one.status == 0).sum() > len(scan) // 2  # most reach equilibrium
    for workers in (2, 5):
        other = results[workers]
        for name in FIELDS:
            assert np.array_equal(getattr(one, name), getattr(other, name), equal_nan=True), \
                (workers, name)
        assert other.approach == one.approach and other.errors == one.errors


def test_spatial_drops_in_several_winds_are_bit_identical_in_any_chunks():
    # Three wind models and two atmospheres shared among the cases: each chunk groups its
    # columns by model differently, compacts at different steps and locates its own events.
    base = table1.case(1)
    winds = [wind.ConstantWind(4.0, -1.0),
             wind.ProfileWind([(0.0, 1.0, 2.0), (100.0, 5.0, -3.0)])
             + wind.make_turbulence('light', 2),
             wind.BoundaryLayerWind(3.0, 2.0, 10.0, exponent=0.2)]
    atmospheres = [None, StandardAtmosphere(300.0)]
    n = 30
    rng = np.random.default_rng(4)
    configs = [dataclasses.replace(base, filling_time=t_f, line_length=l_m)
               for t_f, l_m in zip(rng.uniform(2.0, 12.0, n), rng.uniform(10.0, 60.0, n))]
    kwargs = {'winds': [winds[k % 3] for k in range(n)],
              'atmospheres': [atmospheres[k % 2] for k in range(n)],
              'release_altitudes': list(rng.uniform(80.0, 200.0, n)),
              'headings': list(rng.uniform(0.0, 6.0, n)), 't_end': 120.0}
    one = spatial_batch.run(configs, 0.05, **kwargs)
    assert (one.status == 0).all()
    names = ('status', 'landing_time', 'landing_state', 't_eq', 'state_eq', 'state_final',
             'steps', 'peak_tension', 'peak_tension_time', 'theta_max', 'initial_tension')
    for chunk_size in (2, 7, 16):
        other = spatial_batch.run(configs, 0.05, chunk_size=chunk_size, **kwargs)
        for name in names:
            assert np.array_equal(getattr(one, name), getattr(other, name), equal_nan=True), \
                (chunk_size, name)
        assert other.approach == one.approach
