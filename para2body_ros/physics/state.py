"""
The flight kernel's data layout: the state's named slices per body and the drop's records.

The state of a drop is Cartesian in the drop zone's ENU frame ``map`` (x east, y north, z up),
ground-relative, SI: each body has a slice of :data:`BODY_SIZE` components, position then
velocity::

    y = [x_c, y_c, z_c, u_c, v_c, w_c,   x_p, y_p, z_p, u_p, v_p, w_p]
         cargo (CARGO)                    parachute (PARACHUTE)

The report's planar runs are the special case: heading 0 (x forward), y = 0, and the report's
z down is -z from an origin at the release point.

A drop's inputs are one row of :data:`PARAMETERS` (floats: the configuration's constants,
its canopy, the events' thresholds, the air and where the drop starts); its mutable record
while it flies is one row of :data:`RECORD` (the state, the canopy's phase, the events found,
the event log of the last step). Each name below is the offset of its field; the kernel reads
them as compile-time constants. A field that spans several floats (a state) is a
``(offset, size)`` entry of :data:`SPANS`. More bodies or canopy stages are more slices and
fields here, not new code paths.
"""

MAX_STAGES = 8
"""The most reefing stages a canopy has (:data:`.reefing.MAX_STAGES`)."""

BODIES = ('cargo', 'parachute')
BODY_SIZE = 6
POSITION = 0
VELOCITY = 3
CARGO = 0
PARACHUTE = BODY_SIZE
STATE_SIZE = BODY_SIZE * len(BODIES)
STATE_NAMES = ('x_c', 'y_c', 'z_c', 'u_c', 'v_c', 'w_c',
               'x_p', 'y_p', 'z_p', 'u_p', 'v_p', 'w_p')


def _offsets(names):
    """Return ``{name: offset}`` for a list of names and ``(name, size)`` pairs, and the size."""
    offsets, at = {}, 0
    for entry in names:
        name, size = entry if isinstance(entry, tuple) else (entry, 1)
        offsets[name] = at
        at += size
    return offsets, at


PARAMETERS, PARAMETER_SIZE = _offsets((
    # The equations of motion (D4, D6).
    'line_stiffness', 'line_length', 'cargo_mass', 'cargo_drag', 'cargo_drag_area', 'gravity',
    'canopy_weight', 'half_rho', 'canopy_mass', 'air_density',
    # The canopy (eq 1, D1-D3).
    'nominal_area', 'filling_time', 'reef_time', 'opening', 'nominal_radius',
    'suspension_line_length', 'crown_ratio', 'added_mass_factor', 'canopy_drag_coefficient',
    'conservative',
    # The reefing stages (physics.reefing): their count, each stage's reefed area, filling time
    # (NaN: from the fill constant), fill constant (NaN: none), growth law (0: eq 1; > 0: the
    # power law's exponent) and cutter delay from release (inf: none); the area held from
    # release to the first disreef and the full-open area.
    'stages', ('stage_area', MAX_STAGES), ('stage_fill_time', MAX_STAGES),
    ('stage_fill_constant', MAX_STAGES), ('stage_law', MAX_STAGES),
    ('stage_cutter', MAX_STAGES), 'reefed_area', 'full_area',
    # The events: equilibrium (D7), divergence, the ground plane (z of map; -inf: none).
    'equilibrium_speed', 'equilibrium_band', 'tan_band', 'limit2', 'ground_z',
    # The track, for the report's theta in its vertical plane, and the release (D5); the
    # M-drop loop releases a drop at start_t (0, or a bundle's exit in a stick) from start_*.
    'cos_heading', 'sin_heading', 'aircraft_speed', 'release_speed_air', 'direction_x',
    'direction_y', 'direction_z', 'start_x', 'start_y', 'start_z', 'start_t',
    # The run-in (aircraft_track): 0 'air', the airspeed along the heading, drifting; 1
    # 'ground', the ground track held along the heading by crabbing into the mean wind.
    'ground_track',
    # The air: the atmosphere (0: the configuration's density; 1: US Standard 1976 at an
    # elevation), whether there is any wind (0: still air), then the wind in slots (each a
    # term's floats, as WIND_* below; a slot whose flag or offset is -1/0 is empty): a profile
    # table (its offset in the wind values), the constant wind, a power or log law, a gust, a
    # Dryden history, and the terms that found no slot (first, count in the term list).
    'atmosphere', 'elevation', 'windy',
    'profile', ('constant', 3), 'shear', ('shear_term', 5), 'gust', ('gust_term', 6),
    'dryden', ('dryden_term', 8), 'wind_first', 'wind_count',
))
"""The drop's inputs, one float64 row."""

LOG_SIZE = 2 * MAX_STAGES + 4
"""The most events one step can log (every disreef and opening end, equilibrium, ground)."""

RECORD, RECORD_SIZE = _offsets((
    ('y', STATE_SIZE),
    # The canopy's phase: the first disreef's time, the end of the opening under way (NaN:
    # none), full open passed, and the events found.
    'cut', 'open_at', 'opened', 'equilibrium', 'landed', 'failed',
    # The stages: the release time (the cutters' origin), the stages cut so far, each stage's
    # disreef time (NaN: not yet), the openings started (the last one is under way or done)
    # and each opening's cut time, law, filling time, tau_0 (eq 1), duration, start and end
    # areas and the stage it opens to (N + 1: full open).
    'released_at', 'stage', ('cut_at', MAX_STAGES), 'fills', ('fill_start', MAX_STAGES),
    ('fill_law', MAX_STAGES), ('fill_time', MAX_STAGES), ('fill_tau', MAX_STAGES),
    ('fill_duration', MAX_STAGES), ('fill_from', MAX_STAGES), ('fill_to', MAX_STAGES),
    ('fill_target', MAX_STAGES),
    # The last canopy the stepper evaluated, kept for the next stage at the same time.
    'last_fill', 'last_since', 'last_closed', 'last_mass', 'last_rate', 'last_drag',
    # The event log of the last step: count, then kinds, stages (of a disreef or an opening's
    # end; 0: none), times and states.
    'log_count', ('log_kind', LOG_SIZE), ('log_stage', LOG_SIZE), ('log_t', LOG_SIZE),
    ('log_y', LOG_SIZE * STATE_SIZE),
    # A failed step: its start time, the reason (FAIL_*) and the bad state.
    'fail_t', 'fail_reason', ('fail_y', STATE_SIZE),
))
"""The drop's mutable record while it flies, one float64 row."""

WORK_ROWS = 9
"""Rows of STATE_SIZE scratch floats the kernel steps in (four stages, stage state, ends)."""

# Event kinds of the log (in the order of physics.simulator.EventKind's kernel events): full
# open, equilibrium, ground contact, a disreef (stage i's line cut) and the end of an opening
# at a reefed stage's size (stage i reached).
EVENT_FULL_OPEN, EVENT_EQUILIBRIUM, EVENT_GROUND, EVENT_DISREEF, EVENT_STAGE_OPEN = \
    1, 2, 3, 4, 5

FAIL_NONE, FAIL_NON_FINITE, FAIL_DIVERGING, FAIL_TRACK = 0, 1, 2, 3
FAIL_REASONS = {FAIL_NON_FINITE: 'non-finite state after the step',
                FAIL_DIVERGING: 'diverging state (a body faster than {limit:.6g} m/s) after '
                                'the step',
                FAIL_TRACK: "aircraft_track 'ground' cannot be flown at the release: the "
                            'mean wind there has a crosswind of at least the horizontal '
                            'airspeed, or a headwind that leaves no ground speed'}

# Wind terms (kind codes; each term's floats follow at its start in the wind values).
WIND_CONSTANT = 0    # east, north, up
WIND_PROFILE = 1     # rows, altitudes..., east..., north... (linear, held outside the table)
WIND_POWER = 2       # east_ref, north_ref, z_ref, exponent, ceiling (inf: none)
WIND_LOG = 3         # east_ref, north_ref, z0, ln(z_ref / z0), ceiling
WIND_GUST = 4        # east, north, up, start, rise, pulse (0: ramp, 1: pulse)
WIND_DRYDEN = 5      # history start, samples, 1/period, w20, level, cos axis, sin axis, offset
SLOTS = {WIND_CONSTANT: 'constant', WIND_PROFILE: 'profile', WIND_POWER: 'shear_term',
         WIND_LOG: 'shear_term', WIND_GUST: 'gust_term', WIND_DRYDEN: 'dryden_term'}
"""The parameter slot of each kind of wind term (the first term of a kind goes there)."""
UNSTEADY_TERMS = (WIND_GUST, WIND_DRYDEN)

ATMOSPHERE_CONSTANT, ATMOSPHERE_STANDARD = 0, 1

# The results of a drop flown by the M-drop loop (physics.engine.fly): floats, ints, states.
# Per stage j = 1 .. N + 1 (the canopy held or opening towards stage j; N + 1: full open, no
# line left), the peak tension over the step ends in it and its time; each disreef's time.
RESULT_SPANS = {'stage_peak_tension': MAX_STAGES + 1, 'stage_peak_tension_t': MAX_STAGES + 1,
                'disreef_t': MAX_STAGES}
RESULT, RESULT_SIZE = _offsets((
    't_final', 'landing_t', 'equilibrium_t', 'peak_tension', 'peak_tension_t',
    'contact_tension', 'theta_max', 'initial_tension', 'probe_t', 'fail_t', 'full_open_t',
) + tuple(RESULT_SPANS.items()))
COUNTS, COUNTS_SIZE = _offsets(('status', 'steps', 'passed_far', 'oscillating', 'fail_reason'))
STATES, STATES_SIZE = _offsets(('initial', 'landing', 'equilibrium', 'final', 'probe', 'fail'))

STATUS_LANDED, STATUS_T_END, STATUS_FAILED, STATUS_EQUILIBRIUM = range(4)
