"""The wind that the node's simple settings describe: mean wind, shear, profile, turbulence."""

import math

from .base import CALM, CompositeWind, ConstantWind, finite
from .boundary_layer import BoundaryLayerWind
from .dryden import TURBULENCE_LEVELS, W20_HEIGHT_M
from .profile import ProfileWind
from .turbulence import DrydenTurbulence
from ..errors import InvalidConfigError


def build_wind(east=0.0, north=0.0, *, reference_height_m=10.0, shear_exponent=0.0,
               profile_file='', turbulence='none', turbulence_seed=0, **turbulence_options):
    """
    Compose the wind that a set of simple settings describes (the node's wind parameters).

    The mean wind is (east, north) at every height when shear_exponent is 0, else the power
    law from (east, north) at reference_height_m; a profile file, when given, is added to it
    (leave east and north 0 to fly the profile alone). Turbulence of the given level, when not
    'none', is added with its longitudinal axis along the mean wind at 20 ft (east when that is
    calm) unless turbulence_options say otherwise.

    :returns: a wind model (CALM when every part is zero).
    :raises InvalidConfigError: for a bad value, WindFileError for a bad profile file.
    """
    east = finite('wind_east', east, 'm/s')
    north = finite('wind_north', north, 'm/s')
    shear_exponent = finite('wind_shear_exponent', shear_exponent, '')
    parts = []
    if shear_exponent != 0.0:
        parts.append(BoundaryLayerWind(east, north, reference_height_m, exponent=shear_exponent))
    elif east != 0.0 or north != 0.0:
        parts.append(ConstantWind(east, north))
    if profile_file:
        parts.append(ProfileWind.from_file(profile_file))
    if turbulence not in TURBULENCE_LEVELS:
        accepted = ', '.join(repr(v) for v in TURBULENCE_LEVELS)
        raise InvalidConfigError('turbulence', turbulence, '', f'one of {accepted}')
    if turbulence != 'none':
        mean = CompositeWind(parts).mean_velocity(W20_HEIGHT_M) if parts else (0.0, 0.0, 0.0)
        if not all(math.isfinite(v) for v in mean[:2]):
            raise InvalidConfigError(
                'turbulence', turbulence, '',
                f"'none' while the mean wind at {W20_HEIGHT_M:g} m, its axis, is not finite "
                f'({mean[0]!r}, {mean[1]!r} m/s: wind_reference_height '
                f'{reference_height_m!r} m, wind_shear_exponent {shear_exponent!r})')
        if mean[0] != 0.0 or mean[1] != 0.0:
            turbulence_options.setdefault('axis_yaw_rad', math.atan2(mean[1], mean[0]))
        parts.append(DrydenTurbulence(turbulence, turbulence_seed, **turbulence_options))
    if not parts:
        return CALM
    if len(parts) == 1:
        return parts[0]
    return CompositeWind(parts)
