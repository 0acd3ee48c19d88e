"""Accepted extreme fields (no canopy drag, no gravity) give defined or infinite scales."""

import dataclasses
import math

from para2body_ros.physics import batch, table1


def test_no_canopy_drag_has_an_infinite_penetration():
    config = dataclasses.replace(table1.case(1), canopy_drag_coefficient=0.0)
    assert config.penetration == math.inf and config.dimensionless_line_length == 0.0
    assert config.model_equilibrium_speed == math.inf
    assert config.terminal_speed > 0.0  # the cargo's own drag still limits the descent
    bare = dataclasses.replace(config, cargo_drag_area=0.0)
    assert bare.terminal_speed == math.inf
    assert math.isnan(dataclasses.replace(bare, gravity=0.0).terminal_speed)
    result = batch.run([config, table1.case(1)], 0.05, t_end=10.0)
    assert list(result.status) == [1, 1]  # both run to t_end: nothing fails


def test_no_gravity_has_a_zero_model_speed():
    config = dataclasses.replace(table1.case(1), gravity=0.0, equilibrium_speed=None)
    assert config.model_equilibrium_speed == 0.0 and config.terminal_speed == 0.0
    assert math.isfinite(config.penetration)


def test_table_1_scales_are_unchanged():
    config = table1.case(1)
    total = config.cargo_mass + config.canopy_mass + config.full_open_included_mass
    assert config.penetration == 2.0 * total / (config.air_density * 0.7 * config.nominal_area)
