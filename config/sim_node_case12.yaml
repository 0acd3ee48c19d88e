# Table I case 12: case 1 with an 80-ft line and a 3-s filling time (a hard opening: compare
# the peak tension with case 11, 7 s). Released automatically after 1 s from 1500 ft.
/**:
  ros__parameters:
    case: 12
    release_altitude_m: 457.2
    auto_release_time: 1.0
    reefing_cut_delay: 0.0
