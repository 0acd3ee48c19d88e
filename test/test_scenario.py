"""The scene of a drop (physics.scenario): defaults and ranges once, refusals in one line."""

import dataclasses
import math

from para2body_ros.physics import InvalidConfigError, scenario
from para2body_ros.physics.scenario import DropZone, QUANTITIES, Scenario, WindSettings
from para2body_ros.physics.wind import CALM, TURBULENCE_LEVELS
import pytest


def test_the_default_scene_is_the_nodes_default_drop():
    scene = Scenario()
    assert scene == scenario.DEFAULT
    assert repr(scene.release_altitude) == '457.2'
    assert scene.heading == 0.0 and scene.aircraft_start == (0.0, 0.0)
    assert scene.target is None and scene.aimed_at == (0.0, 0.0)
    assert scene.wind.calm and scene.wind.model() is CALM
    assert scene.atmosphere == 'constant' and scene.atmosphere_model() is None
    assert scene.drop_zone == DropZone(0.0, 0.0, 0.0)
    assert scene.cut_delays == (0.0,) and scene.cut_delay == 0.0


def test_a_scene_is_immutable_and_hashable():
    scene = Scenario(target=(1.0, 2.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.heading = 1.0
    assert hash(scene) == hash(Scenario(target=(1, 2)))
    assert scene.replace(heading=0.5).heading == 0.5 and scene.heading == 0.0
    assert scene.with_wind(east=3.0).wind.east == 3.0


@pytest.mark.parametrize('build, words', [
    (lambda: Scenario(release_altitude=0.0),
     'release_altitude = 0.0 m is out of range: accepted (0, 100000] m'),
    (lambda: Scenario(release_altitude=math.nan), 'release_altitude = nan m is out of range'),
    (lambda: Scenario(heading=7.0), 'heading = 7.0 rad is out of range: accepted [-6.28319, '),
    (lambda: Scenario(heading='east'), "heading = 'east' rad is out of range"),
    (lambda: Scenario(heading=True), 'heading = True rad is out of range'),
    (lambda: Scenario(target=(0.0, 2e6)),
     'target y = 2000000.0 m is out of range: accepted [-1e+06, 1e+06] m'),
    (lambda: Scenario(target=(1.0,)), 'target = (1.0,) m is out of range: accepted (x, y)'),
    (lambda: Scenario(aircraft_start=(math.inf, 0.0)), 'aircraft_start x = inf m'),
    (lambda: Scenario(atmosphere='thin'), "atmosphere = 'thin' is out of range: accepted one of "
                                          "'constant', 'isa'"),
    (lambda: Scenario(cut_delays=(-1.0,)), 'reefing_cut_delay = -1.0 s is out of range'),
    (lambda: Scenario(cut_delays=(1.0, 2.0)), 'accepted one delay (one reefed stage)'),
    (lambda: Scenario(wind=(3.0, 0.0)), 'wind = (3.0, 0.0) is out of range: accepted a '
                                        'WindSettings'),
    (lambda: WindSettings(east=101.0), 'wind_east = 101.0 m/s is out of range: accepted '
                                       '[-100, 100] m/s'),
    (lambda: WindSettings(reference_height=0.0), 'wind_reference_height = 0.0 m is out of '
                                                 'range: accepted (0, 10000] m'),
    (lambda: WindSettings(turbulence='gale'), "turbulence = 'gale' is out of range"),
    (lambda: WindSettings(turbulence_seed=1.5), 'turbulence_seed = 1.5 is out of range: '
                                                'accepted an integer in [0, 4294967295]'),
    (lambda: DropZone(latitude=91.0), 'drop_zone_latitude = 91.0 deg is out of range: '
                                      'accepted [-90, 90] deg'),
])
def test_every_refusal_is_one_line_naming_the_value_and_the_range(build, words):
    with pytest.raises(InvalidConfigError) as error:
        build()
    message = str(error.value)
    assert '\n' not in message and words in message, message


def test_values_are_normalised_to_floats():
    scene = Scenario(release_altitude=300, target=[5, 6], aircraft_start=[1, 2],
                     cut_delays=[2])
    assert scene.release_altitude == 300.0 and isinstance(scene.release_altitude, float)
    assert scene.target == (5.0, 6.0) and scene.aircraft_start == (1.0, 2.0)
    assert scene.cut_delays == (2.0,)
    assert WindSettings(turbulence_seed=7.0).turbulence_seed == 7
    assert Scenario(cut_delays=(None,)).cut_delay is None


def test_the_parameters_of_the_node_round_trip():
    scene = Scenario(heading=1.2, release_altitude=320.0, aircraft_start=(-10.0, 4.0),
                     target=(150.0, 75.0),
                     wind=WindSettings(-3.5, 2.0, 20.0, 0.14, '', 'light', 9),
                     atmosphere='isa', drop_zone=DropZone(51.5, -1.0, 80.0), cut_delays=(1.5,))
    values = scene.parameters()
    assert set(values) == set(scenario.PARAMETERS)
    assert Scenario.from_parameters(values) == scene
    assert Scenario.from_parameters({'reefing_cut_delay': -1.0}).cut_delay is None
    assert Scenario.from_parameters({'target_x': 3.0}).target == (3.0, 0.0)
    assert Scenario.from_parameters({}).target is None
    assert scene.atmosphere_model().elevation_m == 80.0
    with pytest.raises(InvalidConfigError, match='reefing_cut = 1 is out of range: accepted a '
                                                 'scene parameter'):
        Scenario.from_parameters({'reefing_cut': 1})


def test_the_nodes_parameters_take_the_scenes_defaults_and_ranges():
    from para2body_ros.ros import parameters
    # The node's own conventions: a negative cut delay waits for the command, and the seed is a
    # ROS integer parameter of 31 bits.
    own = {'reefing_cut_delay', 'turbulence_seed'}
    for name, q in QUANTITIES.items():
        spec = parameters.SPECS[name]
        assert spec.default == q.default, name
        if name not in own:
            assert (spec.low, spec.high, spec.low_closed, spec.high_closed) == (
                q.low, q.high, q.low_closed, q.high_closed), name
    assert parameters.SPECS['atmosphere'].choices == scenario.ATMOSPHERES
    assert parameters.SPECS['turbulence'].choices == TURBULENCE_LEVELS


def test_the_studies_take_the_scenes_defaults_and_ranges():
    from para2body_ros.studies import carp, montecarlo, scans, sweep
    assert carp.DEFAULT_ALTITUDE == sweep.DEFAULT_RELEASE_ALTITUDE == \
        montecarlo.DEFAULT_RELEASE_ALTITUDE == scenario.DEFAULT_RELEASE_ALTITUDE_M
    assert scans.FLIGHT_DEFAULTS == scans.flight_of(scenario.DEFAULT)
    for name, field in scans.FLIGHT_FIELDS.items():
        q = QUANTITIES[name]
        assert (field.low, field.high, field.low_closed, field.high_closed) == (
            q.low, q.high, q.low_closed, q.high_closed), name
