# Table I case 26: 32,500-lb cargo under a 283-ft canopy, 220-ft line. It needs about 575 m
# (1,880 ft) to reach equilibrium, so it is released from 3000 ft (914.4 m).
/**:
  ros__parameters:
    case: 26
    release_altitude_m: 914.4
    auto_release_time: 1.0
    reefing_cut_delay: 0.0
