"""The wind of the surface layer: a power law or a log law of height, in a fixed direction."""

import math

from .base import finite, WindModel
from .. import kernel
from .. import state as layout
from ..errors import InvalidConfigError


class BoundaryLayerWind(WindModel):
    """
    Wind that grows with height in the surface layer, in a fixed direction.

    Power law u(z) = u_ref (z / z_ref)^alpha, or log law u(z) = u_ref ln(z / z0) / ln(z_ref /
    z0), from a reference wind (east_ref, north_ref) at the reference height z_ref. The wind is
    zero at and below the ground (the log law: at and below z0); above ``ceiling_m`` (the top of
    the boundary layer, optional) it is held at its value there.
    """

    def __init__(self, east_ref, north_ref, reference_height_m=10.0, *, exponent=None,
                 roughness_length_m=None, ceiling_m=None):
        """
        Set the law and its reference.

        :param east_ref: east component at the reference height, m/s.
        :param north_ref: north component at the reference height, m/s.
        :param reference_height_m: reference height z_ref above the ground, m (> 0).
        :param exponent: power-law exponent alpha in [0, 1] (1/7: open country). The default
            law when neither this nor roughness_length_m is given, with alpha = 1/7.
        :param roughness_length_m: log-law roughness length z0, m, in (0, z_ref).
        :param ceiling_m: height above which the wind stays constant, m (None: no ceiling).
        """
        self.east_ref = finite('wind_east', east_ref, 'm/s')
        self.north_ref = finite('wind_north', north_ref, 'm/s')
        z_ref = finite('wind_reference_height', reference_height_m, 'm')
        if z_ref <= 0.0:
            raise InvalidConfigError('wind_reference_height', z_ref, 'm', '> 0')
        self.reference_height_m = z_ref
        if exponent is not None and roughness_length_m is not None:
            raise InvalidConfigError('wind_shear_exponent', exponent, '',
                                     'None when a roughness length (log law) is given')
        if roughness_length_m is None:
            alpha = (1.0 / 7.0 if exponent is None
                     else finite('wind_shear_exponent', exponent, ''))
            if not 0.0 <= alpha <= 1.0:
                raise InvalidConfigError('wind_shear_exponent', alpha, '', 'in [0, 1]')
            self.law, self.exponent, self.roughness_length_m = 'power', alpha, None
            self._floor = 0.0
        else:
            z0 = finite('wind_roughness_length', roughness_length_m, 'm')
            if not 0.0 < z0 < z_ref:
                raise InvalidConfigError('wind_roughness_length', z0, 'm',
                                         f'in (0, {z_ref!r}) (below the reference height)')
            self.law, self.exponent, self.roughness_length_m = 'log', None, z0
            self._floor = z0
            self._log_ref = math.log(z_ref / z0)
        if ceiling_m is not None:
            ceiling_m = finite('wind_ceiling', ceiling_m, 'm')
            if ceiling_m <= self._floor:
                raise InvalidConfigError('wind_ceiling', ceiling_m, 'm', f'> {self._floor!r}')
        self.ceiling_m = ceiling_m

    def terms(self, steady_only=False):
        """Return the law as one power-law or log-law term (:mod:`..state`)."""
        return [self._term(self.east_ref, self.north_ref)]

    def _term(self, east, north):
        ceiling = math.inf if self.ceiling_m is None else self.ceiling_m
        if self.law == 'power':
            return (layout.WIND_POWER, [east, north, self.reference_height_m, self.exponent,
                                        ceiling])
        return (layout.WIND_LOG, [east, north, self.roughness_length_m, self._log_ref, ceiling])

    def factor(self, altitude_m):
        """Return u(z) / u_ref at altitude_m (m): 0 at and below the ground."""
        kind, values = self._term(1.0, 0.0)
        return float(kernel.shear_factor(kind, values, 0, altitude_m))

    def __repr__(self):
        """Show the law and its parameters."""
        law = (f'exponent={self.exponent!r}' if self.law == 'power'
               else f'roughness_length_m={self.roughness_length_m!r}')
        return (f'BoundaryLayerWind({self.east_ref!r}, {self.north_ref!r}, '
                f'{self.reference_height_m!r}, {law}, ceiling_m={self.ceiling_m!r})')
