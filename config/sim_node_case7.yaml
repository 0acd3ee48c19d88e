# Table I case 7: case 1 with a 1-ft line (L = l / S_De = 0.02): the bodies hang together and
# reach equilibrium quickly. Released automatically after 1 s from 1500 ft.
/**:
  ros__parameters:
    case: 7
    release_altitude_m: 457.2
    auto_release_time: 1.0
    reefing_cut_delay: 0.0
