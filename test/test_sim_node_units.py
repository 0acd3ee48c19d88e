"""``sim_node``'s parts without DDS: conversions, the parameter table, the command line."""

import math

from para2body_ros import cli
from para2body_ros.physics import FIELDS, InvalidConfigError, Simulator, table1
from para2body_ros.physics.reefing import ReefingStage
from para2body_ros.ros import conversions, parameters, sim_node
import pytest


def rotate(rotation, vector):
    """Rotate ``vector`` by the rotation about y given as ``(qy, qw)``."""
    qy, qw = rotation
    beta = 2.0 * math.atan2(qy, qw)
    x, y, z = vector
    return (math.cos(beta) * x + math.sin(beta) * z, y, -math.sin(beta) * x + math.cos(beta) * z)


@pytest.mark.parametrize('theta, direction', [
    (math.pi / 2, (0.0, 0.0, 1.0)),  # parachute straight above: identity
    (0.0, (-1.0, 0.0, 0.0)),  # parachute trailing behind on the flight path
    (math.pi / 4, (-math.sqrt(0.5), 0.0, math.sqrt(0.5))),
])
def test_orientation_along_the_line(theta, direction):
    """The body z axis points from the cargo to the parachute."""
    rotated = rotate(conversions.along_line(theta), (0.0, 0.0, 1.0))
    assert rotated == pytest.approx(direction, abs=1e-12)


def test_map_frame_of_a_released_sample():
    """Map point (x, 0, altitude), velocity (u, 0, -w), force on the cargo towards the canopy."""
    sim = Simulator(table1.case(1), released=True, initial_altitude=457.2)
    for _ in range(500):
        sim.step(0.002)
    s = sim.sample()
    messages = conversions.StateMessages(sim.config, 457.2)
    messages.fill(7, s, carried=False)
    p = messages.cargo_pose.pose.position
    assert (p.x, p.y, p.z) == (s.x_c, 0.0, 457.2 - s.z_c) == (s.x_c, 0.0, s.altitude_c)
    v = messages.parachute_twist.twist.linear
    assert (v.x, v.y, v.z) == (s.u_p, 0.0, -s.w_p)
    f = messages.wrench.wrench.force
    assert math.hypot(f.x, f.z) == pytest.approx(s.tension, rel=1e-12)
    up = messages.parachute_pose.pose.position
    along = (up.x - p.x, up.z - p.z)
    assert f.x * along[0] + f.z * along[1] == pytest.approx(s.tension * s.distance, rel=1e-12)
    assert messages.tension.data == s.tension
    assert messages.cargo_pose.header.stamp.nanosec == 7
    assert messages.cargo_pose.header.frame_id == 'map'
    canopy = messages.markers.markers[conversions.CANOPY_ID]
    assert canopy.scale.x == 2.0 * s.canopy_radius
    # Carried -> released: the aircraft marker is deleted once, then left out.
    assert [m.action for m in messages.markers.markers][-1] == conversions.Marker.DELETE
    messages.fill(8, s, carried=False)
    assert len(messages.markers.markers) == 3


def test_physics_parameters_come_from_the_core_fields():
    """One parameter per AirdropConfig field with its range (step 0), changeable while carried."""
    specs = {spec.name: spec for spec in parameters.PHYSICS_PARAMS}
    assert set(specs) == set(FIELDS) | {'momentum_form'} | parameters.REEFING_NAMES
    for name, field in FIELDS.items():
        descriptor = specs[name].descriptor()
        fp_range, = descriptor.floating_point_range
        assert fp_range.step == 0.0
        assert fp_range.to_value == field.high
        assert fp_range.from_value == field.low
        assert field.unit in descriptor.description
        assert specs[name].carried_only and not descriptor.read_only
    assert parameters.SPECS['case'].descriptor().read_only
    config = table1.case(26)
    values = parameters.physics_values(config)
    assert parameters.config_with(table1.case(1), values) == config
    staged = table1.case(26, reefing_stages=(
        ReefingStage(cut_delay=1.0), ReefingStage(ratio=0.4, fill_time=2.0, growth=2.0,
                                                  cut_delay=4.0),
        ReefingStage(ratio=0.7, fill_constant=9.0)))
    values = parameters.physics_values(staged)
    assert values['reefing_stage_ratios'] == [0.0, 0.4, 0.7]
    assert values['reefing_stage_cut_delays'] == [1.0, 4.0, -1.0]
    assert parameters.config_with(table1.case(1), values) == staged


def test_reefing_stage_arrays_are_checked_and_applied_together():
    """A list of numbers per stage; arrays of unequal length refused naming the array."""
    spec = parameters.SPECS['reefing_stage_ratios']
    assert spec.is_array and spec.carried_only
    assert parameters.check(spec, [0.3, 1.0]) is None
    assert parameters.check(spec, []) is None
    assert 'a list of finite numbers' in parameters.check(spec, [0.3, math.nan])
    assert 'at most 8 stages' in parameters.check(spec, [0.1] * 9)
    assert parameters.coerce(spec, [1, 2]) == [1.0, 2.0]
    config = parameters.config_with(table1.case(1), {'reefing_stage_ratios': [0.0, 0.3],
                                                     'reefing_stage_cut_delays': [0.0, 5.0]})
    assert [s.cut_delay for s in config.stages] == [0.0, 5.0]
    with pytest.raises(InvalidConfigError, match=r'^reefing_stage_cut_delays = \[1\.0\] is out '
                                                 r'of range: accepted 2 entries'):
        parameters.config_with(config, {'reefing_stage_cut_delays': [1.0]})
    with pytest.raises(InvalidConfigError, match=r'reefing_stages\[2\]\.ratio = 0\.01'):
        parameters.config_with(config, {'reefing_stage_ratios': [0.0, 0.01]})
    assert parameters.config_with(config, {name: [] for name in parameters.REEFING_NAMES}) \
        == table1.case(1)


def test_exact_range_checks():
    """Open ends, non-finite values and types are refused with value and range named."""
    spec = parameters.SPECS['step_size_s']
    assert parameters.check(spec, 0.001) is None
    assert parameters.check(spec, 1.0) is None
    assert parameters.check(spec, 0.0) == (
        'step_size_s = 0.0 s is out of range: accepted [1e-06, 1] s')
    assert 'not finite' in parameters.check(parameters.SPECS['cargo_mass'], math.inf)
    assert 'wrong type' in parameters.check(parameters.SPECS['steps_per_trigger'], True)
    assert parameters.check(parameters.SPECS['momentum_form'], 'conservative') is None


def test_help_exits_before_ros(capsys):
    """``sim_node --help`` prints the usage (with --ros-args) and returns 0 without rclpy.init."""
    assert sim_node.main(['sim_node', '--help']) == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: sim_node') and '--ros-args' in out
    assert not cli.wants_help(['--ros-args', '-p', 'x:=-h'])


@pytest.mark.parametrize('args, words', [
    (['-p', 'relase_altitude_m:=100.0'], ['unknown parameter relase_altitude_m',
                                          'release_altitude_m?', 'doc/sim_node.md']),
    (['-p', 'release_altitude_m:=high'], ["release_altitude_m = 'high' m", 'expected double',
                                          'accepted (0, 100000] m']),
])
def test_a_bad_override_stops_sim_node_with_one_line(run_main, tmp_path, args, words):
    """A misspelt or mistyped ``-p`` exits 2 with one line, before anything is recorded."""
    done = run_main(['sim_node', '--ros-args', *args])
    assert done.returncode == 2, str(done)
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and 'invalid configuration' in lines[0], str(done)
    for word in words:
        assert word in lines[0], lines[0]
    assert not (tmp_path / 'runs').exists()


@pytest.mark.parametrize('args, words', [
    (['--ros-args', '--params-file', 'missing.yaml'],
     ["cannot read the params file 'missing.yaml'", 'Error opening YAML file']),
    (['--ros-args', '--params-file', 'broken.yaml'],
     ["cannot read the params file 'broken.yaml'", 'line 3']),
    (['--bogus'], ['unrecognized arguments: --bogus', '--ros-args']),
    (['extra', '--ros-args', '-p', 'record:=false'], ['unrecognized arguments: extra']),
])
def test_a_bad_command_line_stops_sim_node_with_one_line(run_main, tmp_path, args, words):
    """A missing or broken params file, or a non-ROS argument: exit 2, one line, no run."""
    (tmp_path / 'broken.yaml').write_text('/**:\n  ros__parameters:\n    cargo_mass: [1,\n')
    done = run_main(['sim_node', *args])
    assert done.returncode == 2, str(done)
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('sim_node: error: '), str(done)
    assert 'Traceback' not in done.stderr and ', at /' not in lines[0], lines[0]
    for word in words:
        assert word in lines[0], lines[0]
    assert not (tmp_path / 'runs').exists()


def test_descriptors_and_preset_values_read_back_as_printed():
    """momentum_form lists its values; release_altitude_m is 457.2, not 457.20000000000005."""
    descriptor = parameters.SPECS['momentum_form'].descriptor()
    assert descriptor.additional_constraints == "one of 'paper', 'conservative'"
    assert descriptor.read_only is False
    assert parameters.SPECS['clock_mode'].descriptor().additional_constraints == (
        "one of 'own', 'follow'")
    assert repr(parameters.DEFAULT_RELEASE_ALTITUDE_M) == '457.2'
    from helpers.env import CONFIG_DIR
    import yaml
    presets = sorted(CONFIG_DIR.glob('sim_node*.yaml'))
    assert presets, CONFIG_DIR
    for path in presets:
        for value in yaml.safe_load(path.read_text())['/**']['ros__parameters'].values():
            assert not isinstance(value, float) or repr(value) in path.read_text(), (path, value)


@pytest.mark.parametrize('value, hint', [
    ('1e7', 'write 1.0e7'), ('-2E-3', 'write -2.0e-3'), ('5e+2', 'write 5.0e+2'),
])
def test_a_yaml_1_1_exponent_string_gets_a_hint(value, hint):
    """YAML 1.1 (PyYAML: launch files, ``ros2 param set``) reads 1e7 as a string."""
    reason = parameters.check(parameters.SPECS['cargo_mass'], value)
    assert 'expected double' in reason and hint in reason, reason
    assert 'write' not in parameters.check(parameters.SPECS['cargo_mass'], 'heavy')


def test_packed_cdr_reads_back_as_the_messages():
    """The node's hand-packed CDR decodes (rclpy) to exactly the messages it stands for."""
    from para2body_ros.ros import cdr
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    from visualization_msgs.msg import MarkerArray
    sim = Simulator(table1.case(1), released=False, initial_altitude=457.2)
    messages = conversions.StateMessages(sim.config, 457.2)
    packer = cdr.MarkerArrayPacker()
    for k in range(1, 3000):
        sim.step(0.002)
        if k == 500:
            sim.release()
            sim.reefing_cut()
        if k % 250 and k not in (499, 500, 501):
            continue
        s = sim.sample()
        messages.fill(k * 2_000_000 + 3 * 10**9, s, carried=sim.release_time is None)
        for msg, data in ((messages.cargo_pose, cdr.pose_stamped(messages.cargo_pose)),
                          (messages.aircraft_pose, cdr.pose_stamped(messages.aircraft_pose)),
                          (messages.parachute_twist, cdr.twist_stamped(messages.parachute_twist)),
                          (messages.wrench, cdr.wrench_stamped(messages.wrench)),
                          (messages.tension, cdr.float64(messages.tension.data))):
            assert deserialize_message(data, type(msg)) == msg
            assert len(data) == len(serialize_message(msg))
        data = packer.pack(messages.markers)
        # (against rclpy's own round trip: the colours are float32 on the wire)
        assert deserialize_message(data, MarkerArray) == deserialize_message(
            serialize_message(messages.markers), MarkerArray)
    assert len(packer._layouts) == 3  # carried (4 markers), the deleting one, released (3)
    clock = deserialize_message(cdr.clock(12, 345), Clock)
    assert (clock.clock.sec, clock.clock.nanosec) == (12, 345)
    assert deserialize_message(cdr.float64(-2.5), Float64).data == -2.5
