"""
The computed air release point: a drop released there lands on the target.

:func:`~para2body_ros.physics.carp.compute_carp` plans with one drop released at the map origin
at t = 0 on a 5 ms step; each check here flies another drop with the single-case core at 1 ms:
the aircraft starts elsewhere, carried, and the cargo leaves it later, where the track crosses
the CARP, in the same wind. That tests the translation and time invariance the method rests on,
and the planning step.
"""

import math
import subprocess
import sys

from para2body_ros.physics import table1
from para2body_ros.physics.carp import (
    compute_carp,
    ground_velocity,
    MeanWind,
    planning_wind,
    simulate_drop,
)
from para2body_ros.physics.geodesy import LocalTangentPlane
from para2body_ros.physics.simulator import EventKind
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.wind import build_wind, ConstantWind, ProfileWind
import pytest

ALTITUDE = 300.0
CARRIED_S = 12.0  # the check drop's aircraft flies this long before it reaches the CARP
CHECK_DT = 1e-3

VEERING_ROWS = [  # speed grows and the wind veers 150 deg from the ground to 600 m
    {'altitude_m': 0.0, 'speed_mps': 3.0, 'from_deg': 180.0},
    {'altitude_m': 100.0, 'speed_mps': 6.0, 'from_deg': 220.0},
    {'altitude_m': 250.0, 'speed_mps': 9.0, 'from_deg': 270.0},
    {'altitude_m': 600.0, 'speed_mps': 12.0, 'from_deg': 330.0},
]


def veering_profile():
    """Return the veering profile of :data:`VEERING_ROWS`."""
    return ProfileWind.from_speed_direction(
        [(r['altitude_m'], r['speed_mps'], r['from_deg']) for r in VEERING_ROWS])


def fly_through(config, wind, plan, heading, *, cut_delay=0.0, dt=CHECK_DT):
    """
    Fly the aircraft over the plan's release point and release there; return the touchdown.

    The aircraft starts CARRIED_S before the release point on its ground track (airspeed
    along the heading plus the wind at its altitude: no crab), carried; the cargo leaves it at
    t = CARRIED_S, a whole number of steps.
    """
    vx, vy = ground_velocity(config, wind, ALTITUDE, heading)
    release = plan.release_point if plan.release_point is not None else plan.point
    start = (release[0] - vx * CARRIED_S, release[1] - vy * CARRIED_S)
    sim = SpatialSimulator(config, heading=heading, release_altitude=ALTITUDE,
                           aircraft_start=start, target=plan.target, wind=wind, released=False)
    sim.run(dt, t_end=CARRIED_S)
    assert sim.t == pytest.approx(CARRIED_S, abs=1e-9)
    position, _ = sim.aircraft_state()
    assert math.dist(position[:2], release) < 1e-6
    sim.release()
    if cut_delay > 0.0:
        sim.run(dt, t_end=CARRIED_S + cut_delay)
    sim.reefing_cut()
    sim.run(dt, t_end=CARRIED_S + 600.0, stop_on=(EventKind.GROUND,))
    assert sim.touchdown is not None
    return sim.touchdown


WINDS = {
    'headwind': (0.0, ConstantWind(-8.0, 0.0)),
    'tailwind': (0.0, ConstantWind(8.0, 0.0)),
    'crosswind': (math.pi / 2, ConstantWind(7.0, 0.0)),  # heading north, wind toward east
    'veering profile': (0.8, veering_profile()),
}


@pytest.mark.parametrize('name', list(WINDS))
def test_a_drop_released_at_the_carp_lands_on_the_target(name):
    heading, wind = WINDS[name]
    config = table1.case(1)
    target = (350.0, -120.0)
    plan = compute_carp(config, wind, altitude=ALTITUDE, heading=heading, target=target)
    landing = fly_through(config, wind, plan, heading)
    assert landing.miss_distance < 0.5, (name, landing.point, target)
    # The offset is that of a drop that really drifts: not the still-air one.
    still = simulate_drop(config, None, altitude=ALTITUDE, heading=heading)
    assert math.dist(plan.drop.offset, still.offset) > 50.0


def test_a_later_reefing_cut_is_planned_for():
    config = table1.case(1)
    wind = ConstantWind(-3.0, 4.0)
    plan = compute_carp(config, wind, altitude=ALTITUDE, heading=0.4, target=(0.0, 0.0),
                        cut_delay=2.5)
    assert fly_through(config, wind, plan, 0.4, cut_delay=2.5).miss_distance < 0.5
    prompt = compute_carp(config, wind, altitude=ALTITUDE, heading=0.4, target=(0.0, 0.0))
    assert math.dist(plan.point, prompt.point) > 5.0  # 2.5 s more of reefed flight


def test_forward_throw_and_drift_in_a_constant_wind():
    # Galilean invariance: the drift is W times the time of fall; the forward throw, the
    # still-air offset, lies along the track.
    config = table1.case(1)
    wind = ConstantWind(5.0, -2.0)
    plan = compute_carp(config, wind, altitude=ALTITUDE, heading=1.1)
    still = simulate_drop(config, None, altitude=ALTITUDE, heading=1.1)
    t = plan.drop.time_of_fall
    assert t == pytest.approx(still.time_of_fall, rel=1e-9)
    assert plan.forward_throw == still.offset
    assert plan.drift == pytest.approx((5.0 * t, -2.0 * t), rel=1e-9)
    assert plan.ballistic_wind == pytest.approx((5.0, -2.0), rel=1e-9)
    along, cross = plan.drop.along_cross(plan.forward_throw)
    assert along > 50.0 and abs(cross) < 1e-6
    assert plan.drop.offset == pytest.approx(
        (plan.forward_throw[0] + plan.drift[0], plan.forward_throw[1] + plan.drift[1]))
    assert plan.point == pytest.approx((-plan.drop.offset[0], -plan.drop.offset[1]))


def test_drift_in_a_sheared_wind_exceeds_the_wind_at_the_cargo():
    # The wind grows from 2 m/s at the ground to 10 m/s at release: the drop drifts faster than
    # the ground wind and slower than the release wind, and faster than the mean wind met by
    # the cargo, since the canopy a line length above it and lagging the shear carries more of
    # the upper air's speed down.
    config = table1.case(1)
    wind = ProfileWind([(0.0, 2.0, 0.0), (ALTITUDE, 10.0, 0.0)])
    plan = compute_carp(config, wind, altitude=ALTITUDE, heading=0.0)
    t = plan.drop.time_of_fall
    assert 2.0 * t < plan.drift[0] < 10.0 * t
    assert plan.drift[1] == 0.0
    assert plan.ballistic_wind[0] > 6.0


def test_the_planning_step_converges():
    config = table1.case(1)
    wind = veering_profile()
    fine = simulate_drop(config, wind, altitude=ALTITUDE, heading=0.8, dt=1e-3)
    for dt in (0.01, 0.005):
        coarse = simulate_drop(config, wind, altitude=ALTITUDE, heading=0.8, dt=dt)
        assert math.dist(coarse.offset, fine.offset) < 0.01
        assert coarse.time_of_fall == pytest.approx(fine.time_of_fall, abs=1e-3)


def test_release_time_and_cross_track_of_a_track_that_misses_the_carp():
    config = table1.case(1)
    heading = 0.0
    wind = ConstantWind(0.0, 6.0)  # crosswind from the south: the track drifts north
    target = (2000.0, 0.0)
    on_track = compute_carp(config, wind, altitude=ALTITUDE, heading=heading, target=target)
    vx, vy = ground_velocity(config, wind, ALTITUDE, heading)
    speed = math.hypot(vx, vy)
    left = (-vy / speed, vx / speed)
    # The aircraft 1500 m short of the CARP along its track and 40 m to its left: the CARP is
    # 40 m right of the track.
    aircraft = (on_track.point[0] - 1500.0 * vx / speed + 40.0 * left[0],
                on_track.point[1] - 1500.0 * vy / speed + 40.0 * left[1])
    plan = compute_carp(config, wind, altitude=ALTITUDE, heading=heading, target=target,
                        aircraft=aircraft, drop=on_track.drop)
    assert plan.point == on_track.point
    assert plan.release_time == pytest.approx(1500.0 / speed, rel=1e-12)
    assert plan.cross_track == pytest.approx(-40.0, abs=1e-9)
    assert plan.miss_distance == pytest.approx(40.0, abs=1e-9)
    # Releasing abeam the CARP, where the plan says the aircraft then is, lands 40 m from the
    # target, where the plan says.
    landing = fly_through(config, wind, plan, heading)
    assert math.dist(landing.point, plan.landing) < 0.5
    assert landing.miss_distance == pytest.approx(40.0, abs=0.5)
    # An aircraft past the CARP: a negative release time.
    behind = compute_carp(config, wind, altitude=ALTITUDE, heading=heading, target=target,
                          aircraft=(on_track.point[0] + vx, on_track.point[1] + vy),
                          drop=on_track.drop)
    assert behind.release_time == pytest.approx(-1.0, rel=1e-12)
    assert behind.cross_track == pytest.approx(0.0, abs=1e-9)


def test_turbulence_is_planned_in_the_mean():
    config = table1.case(1)
    calm = build_wind(4.0, 1.0)
    gusty = build_wind(4.0, 1.0, turbulence='moderate', turbulence_seed=7)
    assert isinstance(planning_wind(gusty), MeanWind)
    assert planning_wind(calm) is calm
    plan_calm = compute_carp(config, calm, altitude=ALTITUDE, heading=0.2, target=(0.0, 0.0))
    plan_gusty = compute_carp(config, gusty, altitude=ALTITUDE, heading=0.2, target=(0.0, 0.0))
    assert plan_gusty.point == pytest.approx(plan_calm.point, abs=1e-9)
    # A drop into the gusts themselves lands elsewhere (a few metres, one seed).
    flown = simulate_drop(config, gusty, altitude=ALTITUDE, heading=0.2)
    assert math.dist(flown.offset, plan_calm.drop.offset) > 0.01


def test_bad_inputs_are_refused_in_one_line():
    config = table1.case(1)
    with pytest.raises(ValueError, match=r'release_altitude = -5.0 m is out of range'):
        compute_carp(config, None, altitude=-5.0)
    with pytest.raises(ValueError, match=r'target = \(nan, 0.0\) m is out of range'):
        compute_carp(config, None, altitude=100.0, target=(math.nan, 0.0))
    with pytest.raises(ValueError, match=r'reefing cut delay = -1.0 s is out of range'):
        simulate_drop(config, None, altitude=100.0, cut_delay=-1.0)


@pytest.mark.parametrize('latitude, north_m_per_deg, east_m_per_deg', [
    # WGS-84 lengths of a degree (meridian arc, parallel), NGA/NIMA TR8350.2 values.
    (0.0, 110574.27, 111319.49),
    (45.0, 111131.75, 78846.81),
    (60.0, 111412.24, 55799.98),
])
def test_tangent_plane_degree_lengths(latitude, north_m_per_deg, east_m_per_deg):
    # The degree lengths of the tangent plane are the local radii of curvature in radians;
    # over a small step they agree with the published lengths of a degree to 1e-4.
    plane = LocalTangentPlane((latitude, 10.0, 50.0))
    lat, lon, alt = plane.geodetic(east_m_per_deg * 1e-3, north_m_per_deg * 1e-3, 5.0)
    assert lat - latitude == pytest.approx(1e-3, rel=1e-4)
    assert lon - 10.0 == pytest.approx(1e-3, rel=1e-4)
    assert alt == 55.0


def test_tangent_plane_round_trip():
    for origin in ((47.3, 8.5, 400.0), (-33.9, 151.2, 0.0), (0.0, 179.99, 10.0)):
        plane = LocalTangentPlane(origin)
        for point in ((0.0, 0.0, 0.0), (1234.5, -987.6, 300.0), (-5000.0, 4000.0, -2.0)):
            lat, lon, alt = plane.geodetic(*point)
            assert -180.0 <= lon <= 180.0
            assert plane.local(lat, lon, alt) == pytest.approx(point, abs=1e-6)
    assert LocalTangentPlane((90.0, 20.0, 0.0)).geodetic(100.0, 0.0)[1] == 20.0


def test_gusty_drops_scatter_about_the_mean_wind_plan():
    # 24 seeded drops in light Dryden turbulence over a power-law boundary layer: their mean
    # landing point is the mean-wind plan's to within 3 standard errors (about 30 m here, the
    # scatter being about 50 m), while a plan that took the reference wind at all heights would
    # put them about 110 m off. Seeded, so the same numbers every run.
    config = table1.case(1)

    def wind(turbulence='none', seed=0):
        return build_wind(6.0, 2.0, reference_height_m=10.0, shear_exponent=1 / 7,
                          turbulence=turbulence, turbulence_seed=seed)
    plan = compute_carp(config, wind('light'), altitude=ALTITUDE, heading=0.3)
    assert plan.point == compute_carp(config, wind(), altitude=ALTITUDE, heading=0.3).point
    offsets = [simulate_drop(config, wind('light', seed), altitude=ALTITUDE, heading=0.3).offset
               for seed in range(24)]
    n = len(offsets)
    for axis in (0, 1):
        values = [o[axis] - plan.drop.offset[axis] for o in offsets]
        mean = sum(values) / n
        spread = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
        assert spread > 5.0  # the gusts do scatter the drops
        assert abs(mean) < 3.0 * spread / math.sqrt(n), (axis, mean, spread)
    unsheared = compute_carp(config, build_wind(6.0, 2.0), altitude=ALTITUDE, heading=0.3)
    assert math.dist(unsheared.point, plan.point) > 60.0


def test_the_release_point_modules_import_no_ros():
    code = ('import sys; import para2body_ros.physics.carp, para2body_ros.physics.geodesy; '
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'rosidl_runtime_py', 'std_msgs', 'geometry_msgs')]; "
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_a_staged_canopy_released_at_its_carp_lands_on_the_target():
    """Cutters at 0.7 and 4.3 s after release, in the veering profile: the plan flies them."""
    from para2body_ros.physics.reefing import ReefingStage
    heading, wind = WINDS['veering profile']
    config = table1.case(1, reefing_stages=(
        ReefingStage(growth=2.0, fill_time=2.0, cut_delay=0.7),
        ReefingStage(ratio=0.3, growth=2.0, fill_time=3.0, cut_delay=4.3)))
    target = (350.0, -120.0)
    plan = compute_carp(config, wind, altitude=ALTITUDE, heading=heading, target=target,
                        cut_delay=0.0)  # an automatic cut does not apply: the cutters do
    vx, vy = ground_velocity(config, wind, ALTITUDE, heading)
    start = (plan.point[0] - vx * CARRIED_S, plan.point[1] - vy * CARRIED_S)
    sim = SpatialSimulator(config, heading=heading, release_altitude=ALTITUDE,
                           aircraft_start=start, target=target, wind=wind, released=False)
    sim.run(CHECK_DT, t_end=CARRIED_S)
    sim.release()
    sim.run(CHECK_DT, t_end=CARRIED_S + 600.0, stop_on=(EventKind.GROUND,))
    assert [round(t - CARRIED_S, 9) for t in sim.cut_times] == [0.7, 4.3]
    assert sim.touchdown.miss_distance < 0.5
    single = compute_carp(table1.case(1), wind, altitude=ALTITUDE, heading=heading,
                          target=target)
    assert math.dist(plan.point, single.point) > 5.0  # the stages change where to release
