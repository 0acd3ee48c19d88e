"""The landing figures of a run: the ``ground`` event's, ``/diagnostics``' and the log line's."""

LANDING_KEYS = ('landing_x_m', 'landing_y_m', 'landing_velocity_east_mps',
                'landing_velocity_north_mps', 'landing_velocity_up_mps', 'time_of_fall_s',
                'miss_distance_m')
"""The landing figures of the ``ground`` event, ``/diagnostics`` and the landing log line."""


def landing_fields(touchdown):
    """
    Return the :data:`LANDING_KEYS` of a :class:`~para2body_ros.physics.spatial.Touchdown`.

    Map x, y; the ground-relative velocity; release to contact; the miss to (target_x,
    target_y); all ``None`` before the landing.
    """
    if touchdown is None:
        return dict.fromkeys(LANDING_KEYS)
    east, north, up = touchdown.velocity
    return {'landing_x_m': touchdown.point[0], 'landing_y_m': touchdown.point[1],
            'landing_velocity_east_mps': east, 'landing_velocity_north_mps': north,
            'landing_velocity_up_mps': up, 'time_of_fall_s': touchdown.time_of_fall,
            'miss_distance_m': touchdown.miss_distance}
