"""A scan gives bit-identical numbers however its configurations are split over workers."""

import dataclasses

import numpy as np
from para2body_ros.physics import batch, table1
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
