# Hardware-in-the-loop: case 1 from 1500 ft, no automatic commands. Your release logic
# publishes std_msgs/Empty on `release` and `reefing_cut` (or calls the Trigger services of the
# same names) and runs with use_sim_time:=true. For lockstep, add `start_paused: true` and
# advance with the `step` service (steps_per_trigger steps per call).
/**:
  ros__parameters:
    case: 1
    release_altitude_m: 457.2
    auto_release_time: -1.0
    reefing_cut_delay: -1.0
    steps_per_trigger: 20
