# An example dispersion file of `montecarlo --dispersions` (and `optimize --dispersions`): each
# entry names a field and its distribution, as text (the --disperse form) or as a mapping.
# Numbers ending in % are relative to the nominal value. See README, "Monte Carlo dispersion".
dispersions:
  filling_time: normal:10%                 # sigma 10 % of the nominal t_f
  canopy_drag_coefficient: normal:5%
  cargo_mass: {distribution: uniform, low: -2%, high: 2%}
  wind_east: {distribution: normal, sigma: 1.5}   # m/s about the nominal (--wind-east)
  wind_north: {distribution: normal, sigma: 1.5}
  wind_speed_scale: {distribution: triangular, low: 0.8, mode: 1.0, high: 1.3}
  wind_direction_offset_deg: normal:10
  release_delay_s: normal:0.5              # aircraft position error along the track
  reefing_cut_delay_s: {distribution: triangular, low: 0, mode: 0.1, high: 0.5}
