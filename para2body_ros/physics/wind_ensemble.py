"""
Many winds at once: one wind per member of an ensemble of drops, as data for the kernel.

A Monte Carlo run gives every drop its own wind (its own constant wind, shear, profile speeds
and directions, its own stretch of turbulence). A :class:`WindEnsemble` holds the members'
parameters as arrays and writes the kernel terms of any set of members in one numpy pass
(:meth:`WindEnsemble.fill`): each member's own profile table, already turned and scaled, and
its place in one shared gust history. :meth:`WindEnsemble.member` gives the same wind of one
member as an ordinary wind model (the same terms, so the same numbers).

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
- ``g``: one shared :class:`.wind.DrydenTurbulence` (``None``: none), sampled at the member's
  own time offset ``tau_i``, so that the members fly through different stretches of one seeded
  gust history.

The rotation and scale are linear, so they are applied once to the constant wind and to the
table rows (a member without shear has its constant wind folded into its table).
"""

import math

import numpy as np

from . import state as layout
from .wind import WindModel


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
    :param turbulence: a :class:`.wind.DrydenTurbulence` shared by the members, or ``None``.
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
        if turbulence is not None and not hasattr(turbulence, 'history'):
            raise TypeError(f'the turbulence of an ensemble is a DrydenTurbulence: not '
                            f'{turbulence!r}')
        self.turbulence = turbulence
        self.steady = turbulence is None
        self.rows = None if profile_rows is None else tuple(tuple(r) for r in profile_rows)
        a = np.radians(self.turn)
        c, s = self.scale * np.cos(a), self.scale * np.sin(a)
        sheared = self.alpha > 0.0
        self._any_sheared = bool(sheared.any())
        # The rotated constant wind: kept apart for the sheared members (it scales with f(z)).
        const_e = self.east * c + self.north * s
        const_n = self.north * c - self.east * s
        self._shear = (np.where(sheared, const_e, 0.0), np.where(sheared, const_n, 0.0))
        flat_e = np.where(sheared, 0.0, const_e)
        flat_n = np.where(sheared, 0.0, const_n)
        if self.rows is None:
            self._flat = (flat_e, flat_n)
            return
        z, e, n = (np.array(col, dtype=float) for col in zip(*self.rows))
        k = z.size
        scale = np.ones((k, m)) if layer_scale is None else np.asarray(layer_scale, float)
        turn = np.zeros((k, m)) if layer_turn_deg is None else np.asarray(layer_turn_deg, float)
        if scale.shape != (k, m) or turn.shape != (k, m):
            raise ValueError(f'the layer arrays have shapes {scale.shape}, {turn.shape}: '
                             f'accepted ({k}, {m})')
        self.z = z
        self.table_east, self.table_north = _turn(e[:, None] * scale, n[:, None] * scale, turn)
        self._tables = (self.table_east * c + self.table_north * s + flat_e,
                        self.table_north * c - self.table_east * s + flat_n)

    def __len__(self):
        """Return the number of members."""
        return self.size

    def _member_terms(self, i):
        """Return member ``i``'s kernel terms, as :meth:`fill` writes them for many."""
        terms = []
        if self.rows is None:
            terms.append((layout.WIND_CONSTANT, [float(self._flat[0][i]),
                                                 float(self._flat[1][i]), 0.0]))
        else:
            terms.append((layout.WIND_PROFILE, [float(self.z.size)] + self.z.tolist()
                          + self._tables[0][:, i].tolist() + self._tables[1][:, i].tolist()))
        if self.alpha[i] > 0.0:
            terms.append((layout.WIND_POWER, [float(self._shear[0][i]),
                                              float(self._shear[1][i]), float(self.z_ref[i]),
                                              float(self.alpha[i]), math.inf]))
        if self.turbulence is not None:
            _, params, model = self.turbulence.terms()[0]
            params[7] = float(self.tau[i])
            terms.append((layout.WIND_DRYDEN, params, model))
        return terms

    def fill(self, data, rows, members, until):
        """
        Write the winds of ``members`` into the parameter rows ``rows`` (one numpy pass).

        The same slots as :meth:`.wind.WindData.add` gives each member's own terms: the
        profile table (turned, scaled, with the constant wind folded in) or the constant wind,
        the power law of a sheared member, its place in the shared gust history.

        :param data: the :class:`.wind.WindData` the tables and the history go to.
        :param until: the latest sim time any member flies to, s (the gust history covers it
            at every member's offset).
        """
        P = layout.PARAMETERS
        i = np.asarray(members, dtype=np.intp)
        m = i.size
        rows[:, P['windy']:P['wind_count'] + 1] = 0.0
        rows[:, P['windy']] = 1.0
        rows[:, P['profile']] = -1.0
        if self.rows is None:
            rows[:, P['constant']] = self._flat[0][i]
            rows[:, P['constant'] + 1] = self._flat[1][i]
        else:
            k = self.z.size
            block = np.concatenate([np.full((m, 1), float(k)), np.broadcast_to(self.z, (m, k)),
                                    self._tables[0][:, i].T, self._tables[1][:, i].T], axis=1)
            rows[:, P['profile']] = data.put(block.ravel()) + block.shape[1] * np.arange(m)
        sheared = self.alpha[i] > 0.0
        if sheared.any():
            term = P['shear_term']
            rows[:, P['shear']] = np.where(sheared, layout.WIND_POWER, 0.0)
            rows[:, term] = self._shear[0][i]
            rows[:, term + 1] = self._shear[1][i]
            rows[:, term + 2] = self.z_ref[i]
            rows[:, term + 3] = self.alpha[i]
            rows[:, term + 4] = math.inf
        if self.turbulence is not None:
            _, params, model = self.turbulence.terms()[0]
            term = P['dryden_term']
            rows[:, P['dryden']] = 1.0
            rows[:, term:term + 8] = params
            rows[:, term] = data.history(model, until + float(self.tau[i].max()))[0]
            rows[:, term + 1] = data.history(model, 0.0)[1]
            rows[:, term + 7] = self.tau[i]

    def member(self, index):
        """Return member ``index``'s wind as a wind model, for the single-drop API."""
        return EnsembleMember(self, int(index))


class EnsembleMember(WindModel):
    """One member of a :class:`WindEnsemble` as an ordinary wind model (its own terms)."""

    def __init__(self, ensemble, index):
        """Take member ``index`` of ``ensemble``."""
        if not 0 <= index < ensemble.size:
            raise IndexError(f'member {index} of an ensemble of {ensemble.size}')
        self.ensemble = ensemble
        self.index = index
        self.steady = ensemble.steady

    def terms(self, steady_only=False):
        """Return the member's terms; its gust history term refers to the shared model."""
        terms = self.ensemble._member_terms(self.index)
        return [t for t in terms if not (steady_only and t[0] == layout.WIND_DRYDEN)]

    def __repr__(self):
        """Name the member."""
        return f'EnsembleMember({self.index} of {self.ensemble.size})'
