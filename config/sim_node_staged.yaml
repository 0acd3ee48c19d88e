# Table I case 1 under a two-stage canopy (doc/sim_node.md, "Reefing stages"; doc/physics.md,
# "Beyond the report: staged reefing"): stage 1 the reefing line's size, its cutter at release;
# stage 2 at 0.3 of the full-open area, its cutter 4 s later; solid cloth, (t/t_f)^2, filling
# 2 s and 3 s. Released 1 s into the run from 1500 ft.
/**:
  ros__parameters:
    case: 1
    auto_release_time: 1.0
    reefing_stage_ratios: [0.0, 0.3]
    reefing_stage_cut_delays: [0.0, 4.0]
    reefing_stage_fill_times: [2.0, 3.0]
    reefing_stage_growths: [2.0, 2.0]
