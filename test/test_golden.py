"""
The flight kernel against the golden results of the engines it replaced (78c5ff8).

Every figure within 1e-9 of its size (relative to max(|value|, 1 unit)): Table I on the planar
core and batch, spatial drops in eleven scenes on the single-drop API and the M-drop engine,
commands at run time, ``sweep --to-ground``, a CARP, and ``montecarlo`` runs, whose drawn
inputs are the same and whose drops land within 1e-6 m of where 78c5ff8 landed them.
``python test/oracles/golden.py`` prints which figures are bit-identical.
"""

from oracles import golden
from oracles import make_golden as mg
import pytest

GROUPS = golden.groups()


@pytest.mark.parametrize('name', list(GROUPS))
def test_the_kernel_reproduces_the_golden_figures(name):
    compute, expected = GROUPS[name]
    tally = golden.compare(mg.plain(compute()), expected)
    assert not tally.far, f'{name}: {tally}; ' + '; '.join(
        f'{path}: {a!r} vs {b!r}' for path, a, b, _ in tally.far[:5])


def test_montecarlo_draws_the_same_inputs_and_lands_within_a_micrometre():
    for key, n, turbulence in (('still_turbulence', 300, 'none'),):
        expected = golden.load('montecarlo')[key]
        got = mg.plain(mg.montecarlo_golden(n, turbulence))
        assert got['inputs'] == expected['inputs']  # the same draws, bit for bit
        for axis in ('east', 'north'):
            worst = max(abs(a - b) for a, b in zip(got[axis], expected[axis]))
            assert worst < 1e-6, (axis, worst)


def test_the_old_batch_error_is_gone_the_drop_flies_as_the_single_core_did():
    """78c5ff8's batch was O(dt) off for a conservative drop with a cut delay; not the kernel."""
    name, index = golden.OLD_BATCH_ERROR
    single = golden.load('spatial')['cut_delay']['single'][index]
    profile = mg.wind.ProfileWind(mg.PROFILE_ROWS)
    got = mg.plain(mg.spatial_batch_run(1e-2, profile, None, 2.0))
    ground = single['events'][-1]
    assert ground['kind'] == 'ground'
    landing = [got['landing_time'][index]] + [row[index] for row in got['landing_state']]
    tally = golden.compare(landing, [ground['t']] + ground['state'])
    assert not tally.far, tally
