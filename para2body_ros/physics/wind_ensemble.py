"""
Many winds at once: one wind per member of an ensemble of drops, vectorised for the batch engine.

A Monte Carlo run gives every drop its own wind (its own constant wind, shear, profile speeds
and directions, its own stretch of turbulence). One wind model object per drop would make the
spatial batch engine evaluate the wind once per drop per stage; a :class:`WindEnsemble` holds
the members' parameters as arrays and evaluates any set of members in one numpy pass
(:meth:`WindEnsemble.velocity_members`), element by element, so a member's wind does not
depend on the other members evaluated with it. :meth:`WindEnsemble.member` gives the same wind
of one member as an ordinary wind model, for the single-case core.

Member ``i``'s wind at altitude z (m above the ground) and time t::

    w_i(z, t) = s_i R(d_i) [f_i(z) (e_i, n_i) + P_i(z)] + g(z, t + tau_i)

- ``(e_i, n_i)``: the constant wind (``wind_east``, ``wind_north``), scaled with height by the
  power law f_i(z) = (z / z_ref,i)^alpha_i (0 at and below the ground) when alpha_i > 0, as
  :class:`.wind.BoundaryLayerWind`; f_i = 1 when alpha_i = 0, as :class:`.wind.ConstantWind`;
- ``P_i(z)``: the profile table (:class:`.wind.ProfileWind`'s interpolation) whose row k has
  its speed multiplied by ``layer_scale[k, i]`` and its direction turned by
  ``layer_turn_deg[k, i]``;
- ``s_i``, ``d_i``: the whole mean wind's speed scale and direction turn (degrees clockwise
  seen from above, as a wind's meteorological direction turns: 270 + 10 = 280);
- ``g``: one shared turbulence model (``None``: none), sampled at the member's own time offset
  ``tau_i``, so that the members fly through different stretches of one seeded gust history.
"""

import math

import numpy as np

from .wind import WindModel

_UNIT = (0.0, 0.0, 0.0)


def _turn(east, north, degrees):
    """Return (east, north) turned clockwise (seen from above) by ``degrees``."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    return east * c + north * s, north * c - east * s


class WindEnsemble:
    """
    The winds of ``M`` members (see the module's formula); every array has one entry per member.

    :param east, north: the constant wind, m/s, shape (M,).
    :param shear_exponent: alpha_i, shape (M,) (0: the same wind at all heights).
    :param reference_height: z_ref,i of the power law, m, shape (M,).
    :param profile_rows: the profile's ``(altitude_m, east_mps, north_mps)`` rows, or ``None``.
    :param layer_scale, layer_turn_deg: shape (rows, M); ``None``: 1 and 0.
    :param speed_scale, turn_deg: s_i and d_i, shape (M,); ``None``: 1 and 0.
    :param turbulence: a wind model shared by the members (``velocity_array``), or ``None``.
    :param time_offset: tau_i, s, shape (M,); ``None``: 0.
    """

    def __init__(self, east, north, *, shear_exponent=None, reference_height=None,
                 profile_rows=None, layer_scale=None, layer_turn_deg=None, speed_scale=None,
                 turn_deg=None, turbulence=None, time_offset=None):
        east = np.asarray(east, dtype=float)
        m = east.size
        self.size = m

        def member_array(value, default):
            if value is None:
                return np.full(m, default)
            value = np.asarray(value, dtype=float)
            if value.shape != (m,):
                raise ValueError(f'an ensemble array has shape {value.shape}: accepted ({m},)')
            return value
        self.east = member_array(east, 0.0)
        self.north = member_array(north, 0.0)
        self.alpha = member_array(shear_exponent, 0.0)
        self.z_ref = member_array(reference_height, 10.0)
        self.scale = member_array(speed_scale, 1.0)
        self.turn = member_array(turn_deg, 0.0)
        self.tau = member_array(time_offset, 0.0)
        self.turbulence = turbulence
        self.rows = None if profile_rows is None else tuple(tuple(r) for r in profile_rows)
        if self.rows is not None:
            z, e, n = (np.array(c, dtype=float) for c in zip(*self.rows))
            k = z.size
            scale = np.ones((k, m)) if layer_scale is None else np.asarray(layer_scale, float)
            turn = (np.zeros((k, m)) if layer_turn_deg is None
                    else np.asarray(layer_turn_deg, float))
            if scale.shape != (k, m) or turn.shape != (k, m):
                raise ValueError(f'the layer arrays have shapes {scale.shape}, {turn.shape}: '
                                 f'accepted ({k}, {m})')
            self.z = z
            self.table_east, self.table_north = _turn(e[:, None] * scale, n[:, None] * scale,
                                                      turn)
        # The mean wind's rotation and scale, once per member.
        a = np.radians(self.turn)
        self._cos = self.scale * np.cos(a)
        self._sin = self.scale * np.sin(a)
        self.steady = turbulence is None

    def __len__(self):
        """Return the number of members."""
        return self.size

    def velocity_members(self, members, altitude_m, t):
        """
        Return the winds of ``members`` (shape (M,)) at altitudes of shape (..., M), (3, ...).

        ``t`` is a scalar or shape (M,); column j is member ``members[j]``.
        """
        h = np.asarray(altitude_m, dtype=float)
        i = np.asarray(members)
        alpha = self.alpha[i]
        sheared = alpha > 0.0
        f = np.ones(h.shape)
        if sheared.any():
            above = h > 0.0
            z_ref = self.z_ref[i]
            safe = np.where(above, h, z_ref)
            power = (safe / z_ref) ** alpha
            f = np.where(sheared, np.where(np.isnan(h), np.nan, np.where(above, power, 0.0)),
                         1.0)
        east = f * self.east[i]
        north = f * self.north[i]
        if self.rows is not None:
            pe, pn = self._profile(i, h)
            east = east + pe
            north = north + pn
        c, s = self._cos[i], self._sin[i]
        out = np.stack([east * c + north * s, north * c - east * s, np.zeros(h.shape)])
        if self.turbulence is not None:
            time = np.broadcast_to(np.asarray(t, dtype=float) + self.tau[i], h.shape)
            out = out + self.turbulence.velocity_array(h, time)
        return out

    def _profile(self, i, h):
        """Return the members' profile winds (east, north) at ``h`` (linear, held outside)."""
        z = self.z
        if z.size == 1:
            shape = h.shape
            return (np.broadcast_to(self.table_east[0, i], shape),
                    np.broadcast_to(self.table_north[0, i], shape))
        k = np.clip(np.searchsorted(z, h, side='right'), 1, z.size - 1)
        z0 = z[k - 1]
        frac = (h - z0) / (z[k] - z0)
        frac = np.where(frac < 0.0, 0.0, np.where(frac > 1.0, 1.0, frac))
        frac = np.where(np.isnan(h), np.nan, frac)
        cols = np.broadcast_to(i, h.shape)
        e0, e1 = self.table_east[k - 1, cols], self.table_east[k, cols]
        n0, n1 = self.table_north[k - 1, cols], self.table_north[k, cols]
        return e0 + frac * (e1 - e0), n0 + frac * (n1 - n0)

    def member(self, index):
        """Return member ``index``'s wind as a wind model (``velocity``) for the single case."""
        return EnsembleMember(self, int(index))


class EnsembleMember(WindModel):
    """One member of a :class:`WindEnsemble` as an ordinary wind model (its scalar form)."""

    def __init__(self, ensemble, index):
        """Take member ``index`` of ``ensemble``."""
        if not 0 <= index < ensemble.size:
            raise IndexError(f'member {index} of an ensemble of {ensemble.size}')
        self.ensemble = ensemble
        self.index = index
        self.steady = ensemble.steady
        e = ensemble
        self._alpha = float(e.alpha[index])
        self._z_ref = float(e.z_ref[index])
        self._ref = (float(e.east[index]), float(e.north[index]))
        self._cos = float(e._cos[index])
        self._sin = float(e._sin[index])
        self._tau = float(e.tau[index])
        if e.rows is not None:
            self._z = [float(v) for v in e.z]
            self._e = [float(v) for v in e.table_east[:, index]]
            self._n = [float(v) for v in e.table_north[:, index]]

    def mean_velocity(self, altitude_m):
        """Return the member's mean wind (east, north, 0), m/s, at altitude_m (m)."""
        h = altitude_m
        if self._alpha > 0.0:
            f = (h / self._z_ref) ** self._alpha if h > 0.0 else (math.nan if h != h else 0.0)
        else:
            f = 1.0
        east = f * self._ref[0]
        north = f * self._ref[1]
        if self.ensemble.rows is not None:
            z = self._z
            if len(z) == 1 or h <= z[0]:
                pe, pn = self._e[0], self._n[0]
            elif not h < z[-1]:
                pe, pn = self._e[-1], self._n[-1]
            else:
                k = int(np.searchsorted(z, h, side='right'))
                frac = (h - z[k - 1]) / (z[k] - z[k - 1])
                pe = self._e[k - 1] + frac * (self._e[k] - self._e[k - 1])
                pn = self._n[k - 1] + frac * (self._n[k] - self._n[k - 1])
            east = east + pe
            north = north + pn
        c, s = self._cos, self._sin
        return east * c + north * s, north * c - east * s, 0.0

    def velocity(self, altitude_m, t):
        """Return the member's wind (east, north, up), m/s, at altitude_m (m) and time t (s)."""
        mean = self.mean_velocity(altitude_m)
        gusts = self.ensemble.turbulence
        if gusts is None:
            return mean
        g = gusts.velocity(altitude_m, t + self._tau)
        return mean[0] + g[0], mean[1] + g[1], mean[2] + g[2]

    def velocity_array(self, altitude_m, t):
        """Return the member's wind at many points, shape (3, ...)."""
        h = np.asarray(altitude_m, dtype=float)
        return self.ensemble.velocity_members(np.full(h.shape[-1:] if h.ndim else (), self.index),
                                              h, t)

    def __repr__(self):
        """Name the member."""
        return f'EnsembleMember({self.index} of {self.ensemble.size})'
