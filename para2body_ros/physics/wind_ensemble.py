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
        self._gust_cache = None
        self._members_cache = None
        self._tables()

    def _tables(self):
        """
        Precompute what :meth:`velocity_members` looks up: the mean wind, rotated, per member.

        The rotation and scale are linear, so they are applied once to the constant wind and to
        the table rows instead of at every query; a member without shear has its constant wind
        folded into its profile table. Each table interval k of member i holds the intercept and
        slope of the rotated (east, north) line, so that the wind at a height hc clamped to the
        table is ``b + hc s``: one lookup of four numbers. The results equal the per-query form
        to rounding.
        """
        c, s = self._cos, self._sin
        sheared = self.alpha > 0.0
        self._sheared = sheared
        self._any_sheared = bool(sheared.any())
        # The rotated constant wind: kept apart for the sheared members (it scales with f(z)).
        const_e = self.east * c + self.north * s
        const_n = self.north * c - self.east * s
        self._shear_e = np.where(sheared, const_e, 0.0)
        self._shear_n = np.where(sheared, const_n, 0.0)
        flat_e = np.where(sheared, 0.0, const_e)
        flat_n = np.where(sheared, 0.0, const_n)
        self._intervals = 0
        if self.rows is None:
            self._flat = (flat_e, flat_n)
            return
        te = self.table_east * c + self.table_north * s + flat_e
        tn = self.table_north * c - self.table_east * s + flat_n
        k = self.z.size
        if k == 1:
            self._flat = (te[0], tn[0])
            return
        dz = np.diff(self.z)[:, None]
        slope_e = (te[1:] - te[:-1]) / dz
        slope_n = (tn[1:] - tn[:-1]) / dz
        zk = self.z[:-1, None]
        table = np.stack([te[:-1] - zk * slope_e, slope_e, tn[:-1] - zk * slope_n, slope_n],
                         axis=-1)  # (k - 1, M, 4)
        self._table = np.ascontiguousarray(np.swapaxes(table, 0, 1)).reshape(-1, 4)
        self._intervals = k - 1
        self._base = np.arange(self.size) * (k - 1)
        step = self.z[1] - self.z[0]
        self._uniform = bool(np.array_equal(self.z, self.z[0] + step * np.arange(k)))
        self._inv_step = 1.0 / step

    def __len__(self):
        """Return the number of members."""
        return self.size

    def velocity_members(self, members, altitude_m, t):
        """
        Return the winds of ``members`` (shape (M,)) at altitudes of shape (..., M), (3, ...).

        ``t`` is a scalar or shape (M,); column j is member ``members[j]``. Every operation is
        element-wise: a column's wind does not depend on the other columns.
        """
        h = np.asarray(altitude_m, dtype=float)
        i = np.asarray(members)
        base, tau, sheared = self._gathered(members)
        out = np.empty((3,) + h.shape)
        east, north = out[0], out[1]
        if self._intervals:
            self._profile(base, h, east, north)
        else:
            flat_e, flat_n = self._flat
            east[...] = flat_e[i]
            north[...] = flat_n[i]
            if np.isnan(h).any():
                east[np.isnan(h)] = np.nan
                north[np.isnan(h)] = np.nan
        if sheared:
            # The power law f(z) = (z / z_ref)^alpha, 0 at and below the ground, NaN for NaN.
            alpha = self.alpha[i]
            z_ref = self.z_ref[i]
            above = h > 0.0
            f = np.where(above, h, z_ref)
            f /= z_ref
            f **= alpha
            f[~above] = 0.0
            f[np.isnan(h)] = np.nan
            east += f * self._shear_e[i]
            north += f * self._shear_n[i]
        out[2] = 0.0
        if self.turbulence is None:
            return out
        if hasattr(self.turbulence, 'add_gusts'):
            # The gusts at the members' own times: once per member, whatever the altitudes,
            # and kept for the next query at the same time of the same members (the two middle
            # stages of a Runge-Kutta step share it).
            cached = self._gust_cache
            if (cached is not None and cached[0] is members and np.ndim(t) == 0
                    and cached[1] == t):
                unit = cached[2]
            else:
                unit = self.turbulence.enu_unit_gusts(np.asarray(t, dtype=float) + tau)
                self._gust_cache = (members, t, unit) if np.ndim(t) == 0 else None
            self.turbulence.add_gusts(out, h, None, unit)
            return out
        time = np.asarray(t, dtype=float) + tau
        return out + self.turbulence.velocity_array(h, np.broadcast_to(time, h.shape))

    def _gathered(self, members):
        """
        Return ``(table offsets, tau, any sheared)`` of ``members``, kept for the same array.

        The batch engine asks again and again for the same columns (one array until it drops
        the finished cases), so their lookups are gathered once.
        """
        cached = self._members_cache
        if cached is None or cached[0] is not members:
            i = np.asarray(members)
            base = self._base[i] if self._intervals else None
            sheared = self._any_sheared and bool(self._sheared[i].any())
            cached = (members, base, self.tau[i], sheared)
            self._members_cache = cached
        return cached[1:]

    def _profile(self, base, h, east, north):
        """Write the members' profile winds (east, north) at ``h`` (linear, held outside)."""
        z = self.z
        hc = np.clip(h, z[0], z[-1])  # NaN stays NaN
        if self._uniform:
            u = hc - z[0]
            u *= self._inv_step
        else:
            u = np.searchsorted(z, hc, side='right').astype(float)
            u -= 1.0
        # The interval of each height (NaN: the first, its value stays NaN through hc).
        np.fmax(u, 0.0, out=u)
        np.minimum(u, self._intervals - 1, out=u)
        k = u.astype(np.intp)
        k += base
        row = np.take(self._table, k, axis=0)
        np.multiply(hc, row[..., 1], out=east)
        east += row[..., 0]
        np.multiply(hc, row[..., 3], out=north)
        north += row[..., 2]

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
