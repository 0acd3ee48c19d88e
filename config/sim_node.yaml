# sim_node: the default drop. Table I case 1 (3,250-lb cargo, 100-ft canopy, 140-ft line),
# released automatically 1 s into the run from 1500 ft (457.2 m), reefing line cut at release
# (the report's t = 0), real time. Run:
#   ros2 run para2body_ros sim_node --ros-args --params-file config/sim_node.yaml
# Every parameter is listed in the README (section "sim_node"); floats need a decimal point.
/**:
  ros__parameters:
    case: 1
    release_altitude_m: 457.2
    aircraft_track: ground    # hold the ground track along heading, crabbing (air: drift)
    auto_release_time: 1.0
    reefing_cut_delay: 0.0
    step_size_s: 0.001
    real_time_factor: 1.0
    publish_rate_hz: 50.0
    clock_rate_hz: 1000.0
    path_interval_s: 0.5
