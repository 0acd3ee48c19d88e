"""
Table I of the report: the 58 airdrop cases, from the package data ``data/table1.csv``.

The file keeps the report's imperial values as printed (blanks filled from case 1); they are
converted to SI once, here. Each case's equilibrium test uses the table's V_e (D7).
"""

import csv
import dataclasses
import functools
from importlib import resources

from .config import AirdropConfig
from .errors import InvalidConfigError

CASES = range(1, 59)
"""The case numbers, 1 to 58."""


@functools.lru_cache(maxsize=1)
def rows():
    """Return ``{case: {column: value}}`` with the imperial values of the table as floats."""
    source = resources.files(__package__).joinpath('data', 'table1.csv')
    with source.open(newline='') as stream:
        lines = [line for line in stream if not line.startswith('#')]
    table = {}
    for row in csv.DictReader(lines):
        table[int(row.pop('case'))] = {key: float(value) for key, value in row.items()}
    if sorted(table) != list(CASES):
        raise RuntimeError(f'{source} holds cases {sorted(table)}, expected 1 to 58')
    return table


def row(number):
    """
    Return the imperial row of case ``number`` as a new dict.

    :raises InvalidConfigError: for a number outside 1 to 58.
    """
    if isinstance(number, bool) or not isinstance(number, int) or number not in CASES:
        raise InvalidConfigError('case', number, '', 'an integer in [1, 58]')
    return dict(rows()[number])


def case(number, **overrides):
    """
    Return the :class:`AirdropConfig` of Table I case ``number``.

    :param overrides: SI fields to change (e.g. ``momentum_form='conservative'``).
    """
    r = row(number)
    config = AirdropConfig.from_imperial(
        W_c=r['W_c_lbf'], CDS_c=r['C_Dc'] * r['S_c_ft2'], W_p=r['W_p_lbf'], mu=r['mu'],
        C_Dp=r['C_Dp'], D_p0=r['D_p0_ft'], V_a=r['V_a_fps'], V_r=r['V_r_fps'],
        Phi_0=r['Phi_0_deg'], l_r=r['l_r_ft'], k=r['k_lbf_per_ft'], l=r['l_ft'], t_f=r['t_f_s'],
        f=r['f_ft'], V_e=r['V_e_fps'])
    if overrides:
        config = dataclasses.replace(config, **overrides)
    return config


def reference(number):
    """Return the table's calculated parameters ``(S_De in ft, V_e in fps)`` of a case."""
    r = row(number)
    return r['S_De_ft'], r['V_e_fps']
