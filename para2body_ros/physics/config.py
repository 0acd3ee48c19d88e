"""
The validated, immutable description of one airdrop: cargo, canopy, line and release.

:class:`AirdropConfig` holds SI values (kg, m, m^2, s, N/m, rad). Build it from SI keywords, or
from the report's imperial inputs with :meth:`AirdropConfig.from_imperial`; Table I cases come
from :mod:`para2body_ros.physics.table1`. Every invalid value raises
:class:`~para2body_ros.physics.errors.InvalidConfigError` naming the field, the value and the
accepted range, so a bad configuration can never reach the integrator.
"""

import dataclasses
from dataclasses import dataclass
import functools
import math
import numbers

from . import canopy, reefing
from .errors import InvalidConfigError
from .units import FT, G_REPORT, LBF, LBF_PER_FT, RHO_REPORT

MOMENTUM_FORMS = ('paper', 'conservative')
"""``paper``: m_p dV_p/dt = F (the report's eq 4); ``conservative``: d(m_p V_p)/dt = F (D6)."""


@dataclass(frozen=True)
class FieldSpec:
    """
    One configuration field: unit, report symbol, accepted range and imperial conversion.

    ``imperial`` converts the report's unit to SI by multiplication (0 when the field has no
    imperial form). The range is ``low < value < high`` with each end closed where
    ``low_closed``/``high_closed`` says so.
    """

    name: str
    unit: str
    symbol: str
    description: str
    low: float = 0.0
    high: float = math.inf
    low_closed: bool = False
    high_closed: bool = False
    imperial: float = 1.0
    imperial_unit: str = ''

    def accepted(self):
        """Return the accepted range as a phrase, e.g. ``'in (0, inf) kg'``."""
        lo = '[' if self.low_closed else '('
        hi = ']' if self.high_closed else ')'
        return f'{lo}{self.low:g}, {self.high:g}{hi} {self.unit}'.rstrip()

    def contains(self, value):
        """Return whether ``value`` is a finite number inside the range."""
        if not math.isfinite(value):
            return False
        above = value >= self.low if self.low_closed else value > self.low
        below = value <= self.high if self.high_closed else value < self.high
        return above and below


_MASS = LBF / G_REPORT  # kg per lbf of weight at the report's gravity

FIELDS = {spec.name: spec for spec in (
    FieldSpec('cargo_mass', 'kg', 'W_c', 'cargo mass m_c (the report gives its weight W_c)',
              imperial=_MASS, imperial_unit='lbf'),
    FieldSpec('cargo_drag_area', 'm^2', 'CDS_c', 'cargo drag area C_Dc S_c; 0 turns drag off',
              low_closed=True, imperial=FT**2, imperial_unit='ft^2'),
    FieldSpec('canopy_mass', 'kg', "W'_p", "canopy mass m'_p (the report gives its weight W'_p)",
              imperial=_MASS, imperial_unit='lbf'),
    FieldSpec('added_mass_factor', '', 'mu', 'additional (apparent) mass factor mu',
              high=10.0, low_closed=True, high_closed=True),
    FieldSpec('canopy_drag_coefficient', '', 'C_Dp',
              'canopy drag coefficient C_Dp on the nominal area S0; 0 turns drag off',
              high=5.0, low_closed=True, high_closed=True),
    FieldSpec('canopy_diameter', 'm', 'D_p0', 'nominal canopy diameter D_p0',
              imperial=FT, imperial_unit='ft'),
    FieldSpec('aircraft_speed', 'm/s', 'V_a', 'aircraft airspeed V_a', high=1000.0,
              high_closed=True, imperial=FT, imperial_unit='fps'),
    FieldSpec('release_speed', 'm/s', 'V_r',
              'cargo speed relative to the aircraft at release V_r (cargo leaves at V_a - V_r)',
              high=1000.0, low_closed=True, imperial=FT, imperial_unit='fps'),
    FieldSpec('flight_path_angle', 'rad', 'Phi_0',
              'flight-path angle Phi_0 at release, positive below the horizontal (diving)',
              low=-math.pi / 2, high=math.pi / 2, imperial=math.pi / 180, imperial_unit='deg'),
    FieldSpec('reefing_line_length', 'm', 'l_r', 'reefing line length l_r',
              imperial=FT, imperial_unit='ft'),
    FieldSpec('line_stiffness', 'N/m', 'k', 'spring constant k of the parachute-cargo line',
              imperial=LBF_PER_FT, imperial_unit='lbf/ft'),
    FieldSpec('line_length', 'm', 'l', 'unstretched line length l between the centres of mass',
              imperial=FT, imperial_unit='ft'),
    FieldSpec('filling_time', 's', 't_f', 'parachute filling time t_f (line stretch to full open)',
              imperial=1.0, imperial_unit='s'),
    FieldSpec('suspension_line_length', 'm', 'f', 'suspension line length f',
              imperial=FT, imperial_unit='ft'),
    FieldSpec('crown_ratio', '', 'b/r', 'minor over major semi-axis of the canopy crown (D3)',
              high=1.0, high_closed=True),
    FieldSpec('air_density', 'kg/m^3', 'rho', 'constant air density rho', high=10.0,
              imperial=RHO_REPORT / 0.002377, imperial_unit='slug/ft^3'),
    FieldSpec('gravity', 'm/s^2', 'g', 'gravitational acceleration; 0 turns gravity off',
              high=100.0, low_closed=True, imperial=FT, imperial_unit='ft/s^2'),
    FieldSpec('equilibrium_speed', 'm/s', 'V_e',
              'V_e of the equilibrium test (D7); None: the model value sqrt(g eps S_De)',
              imperial=FT, imperial_unit='fps'),
    FieldSpec('equilibrium_band', 'rad', 'dtheta_e',
              'equilibrium needs |theta - 90 deg| below this (D7)', high=math.pi / 2),
    FieldSpec('equilibrium_speed_factor', '', 'V_c/V_e',
              'equilibrium needs V_c below this times V_e (D7)', high=10.0),
)}
"""Every numeric field of :class:`AirdropConfig`, in declaration order."""


@dataclass(frozen=True)
class AirdropConfig:
    """
    One airdrop configuration in SI (see :data:`FIELDS` for units and ranges).

    Frozen: derive variants with :func:`dataclasses.replace`, which validates again.
    """

    cargo_mass: float
    cargo_drag_area: float
    canopy_mass: float
    canopy_diameter: float
    aircraft_speed: float
    release_speed: float
    reefing_line_length: float
    line_stiffness: float
    line_length: float
    filling_time: float
    suspension_line_length: float
    added_mass_factor: float = 0.0
    canopy_drag_coefficient: float = 0.7
    flight_path_angle: float = 0.0
    crown_ratio: float = 0.68
    air_density: float = RHO_REPORT
    gravity: float = G_REPORT
    equilibrium_speed: float | None = None
    equilibrium_band: float = math.radians(5.0)
    equilibrium_speed_factor: float = 1.05
    momentum_form: str = 'paper'
    reefing_stages: tuple = ()

    def __post_init__(self):
        """Validate every field and the geometry they imply together."""
        for name, spec in FIELDS.items():
            value = getattr(self, name)
            if value is None and name == 'equilibrium_speed':
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise InvalidConfigError(name, value, spec.unit, 'a finite number '
                                         + spec.accepted())
            if not spec.contains(float(value)):
                raise InvalidConfigError(name, value, spec.unit, spec.accepted())
            object.__setattr__(self, name, float(value))
        if self.momentum_form not in MOMENTUM_FORMS:
            raise InvalidConfigError('momentum_form', self.momentum_form, '',
                                     ' or '.join(repr(m) for m in MOMENTUM_FORMS))
        if self.release_speed >= self.aircraft_speed:
            raise InvalidConfigError(
                'release_speed', self.release_speed, 'm/s',
                f'in [0, aircraft_speed = {self.aircraft_speed:g}) m/s, so that the cargo '
                'leaves the aircraft moving forward')
        self._check_geometry()
        stages = reefing.stages_from(self.reefing_stages)
        object.__setattr__(self, 'reefing_stages', tuple(
            stage.validate(f'reefing_stages[{i}]') for i, stage in enumerate(stages, 1)))
        self.stages  # the sequence, checked together (cached)

    def _check_geometry(self):
        r_max = self.full_open_radius
        # r_i < r holds for every canopy: it needs r < R / 1.32 (R - 1.32 r + f > f), and the
        # largest r is sqrt(0.40456) R = 0.636 R < 0.758 R (D1). So r_i >= r cannot happen.
        # The frustum of eq 12 needs f > r_i at full open, i.e. f r / (R - 1.32 r + f) < f,
        # i.e. f > 2.32 r_max - R.
        f_min = (1.0 + canopy.INLET_SLOPE) * r_max - self.nominal_radius
        if not self.suspension_line_length > f_min:
            raise InvalidConfigError(
                'suspension_line_length', self.suspension_line_length, 'm',
                f'> {f_min:.6g} m (= 2.32 r - R fully open: the frustum of eq 12 needs the '
                'suspension lines longer than the inlet radius)')
        r_i_max = canopy.inlet_radius(r_max, self.nominal_radius, self.suspension_line_length)
        if not self.reefed_radius < r_max:
            # The reefed skirt must be smaller than the full-open skirt.
            raise InvalidConfigError(
                'reefing_line_length', self.reefing_line_length, 'm',
                f'in (0, {2 * math.pi * r_i_max:.6g}) m: the reefed skirt must be smaller '
                'than the full-open one (2 pi r_i)')

    @classmethod
    def from_imperial(cls, *, W_c, CDS_c, W_p, D_p0, V_a, V_r, l_r, k, l, t_f, f,  # noqa: E741
                      mu=0.0, C_Dp=0.7, Phi_0=0.0, V_e=None, **si):
        """
        Build a configuration from the report's imperial inputs (keyword names as in Table I).

        Weights in lbf (converted to mass at the report's g), lengths in ft, areas in ft^2,
        speeds in fps, Phi_0 in degrees, k in lbf/ft, t_f in s. Further keywords are SI fields
        (e.g. ``momentum_form='conservative'``), passed through unchanged.
        """
        values = {'W_c': W_c, 'CDS_c': CDS_c, "W'_p": W_p, 'D_p0': D_p0, 'V_a': V_a,
                  'V_r': V_r, 'l_r': l_r, 'k': k, 'l': l, 't_f': t_f, 'f': f, 'mu': mu,
                  'C_Dp': C_Dp, 'Phi_0': Phi_0, 'V_e': V_e}
        kwargs = {}
        given = {}
        for spec in FIELDS.values():
            if spec.symbol in values:
                value = values[spec.symbol]
                kwargs[spec.name] = None if value is None else _scaled(spec, value)
                given[spec.name] = f'{spec.symbol} = {value!r} {spec.imperial_unit}'.rstrip()
        kwargs.update(si)
        try:
            return cls(**kwargs)
        except InvalidConfigError as error:
            if error.field not in given or error.field in si:
                raise
            raise InvalidConfigError(error.field, error.value, error.unit, error.accepted,
                                     given=given[error.field]) from None

    def to_dict(self):
        """Return the fields as a plain ``dict`` (SI), suitable for JSON or YAML."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values):
        """Build a configuration from :meth:`to_dict` output; unknown keys raise."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise InvalidConfigError(unknown[0], values[unknown[0]], '',
                                     'one of ' + ', '.join(sorted(known)))
        return cls(**values)

    # Derived quantities (D1-D3, and the report's S_De / V_e definitions).

    @functools.cached_property
    def stages(self):
        """
        Return the canopy's reefing stages as the kernel flies them (:class:`.reefing.Stage`).

        Without ``reefing_stages``: one stage, the report's (the reefing line's size, the
        filling time, eq 1, cut by command).
        """
        return reefing.resolve(self)

    @functools.cached_property
    def reefed_area(self):
        """Return the projected area the canopy holds from release to its first disreef, m^2."""
        return reefing.reefed_area(self, self.stages)

    @property
    def nominal_radius(self):
        """Nominal canopy radius R = D_p0 / 2, in m."""
        return self.canopy_diameter / 2.0

    @functools.cached_property
    def nominal_area(self):
        """Nominal canopy area S0 = pi D_p0^2 / 4, in m^2."""
        return canopy.nominal_area(self.canopy_diameter)

    @functools.cached_property
    def full_open_area(self):
        """Projected area fully open, 0.40456 S0, in m^2 (D1)."""
        return canopy.FULL_OPEN_FRACTION * self.nominal_area

    @functools.cached_property
    def full_open_radius(self):
        """Projected radius fully open, sqrt(0.40456 S0 / pi), in m."""
        return math.sqrt(self.full_open_area / math.pi)

    @functools.cached_property
    def reefed_radius(self):
        """Projected radius of the reefed canopy from the reefing line, in m (D2)."""
        return canopy.reefed_radius(self.reefing_line_length, self.canopy_diameter,
                                    self.suspension_line_length)

    @functools.cached_property
    def reef_time_unclamped(self):
        """t_r before clamping at 0; NaN when no t_r >= 0 reproduces the reefed area (D2)."""
        return canopy.unclamped_reef_time(math.pi * self.reefed_radius**2,
                                          self.canopy_diameter, self.filling_time)

    @property
    def reef_time_clamped(self):
        """Whether t_r was clamped to 0 because the reefing line is too short for eq 1 (D2)."""
        t_r = self.reef_time_unclamped
        return not t_r >= 0.0

    @functools.cached_property
    def reef_time(self):
        """t_r of eq 1, in s: the reefed area is eq 1 at t = 0 (D2), clamped at 0."""
        return 0.0 if self.reef_time_clamped else self.reef_time_unclamped

    @property
    def opening_duration(self):
        """Time from the reefing cut to full open, t_f - t_r, in s."""
        return self.filling_time - self.reef_time

    @functools.cached_property
    def full_open_included_mass(self):
        """Included air mass fully open, m_iae, in kg (D3)."""
        m_ia, _, _ = canopy.canopy_mass(self.full_open_area, 0.0, self)
        return m_ia

    @functools.cached_property
    def penetration(self):
        """
        S_De = 2 (m_c + m'_p + m_iae) / (rho C_Dp S0), in m: the report's length scale.

        Infinite without canopy drag (C_Dp = 0).
        """
        total = self.cargo_mass + self.canopy_mass + self.full_open_included_mass
        if self.canopy_drag_coefficient == 0.0:
            return math.inf  # no canopy drag (an accepted value): nothing ends the penetration
        return 2.0 * total / (self.air_density * self.canopy_drag_coefficient
                              * self.nominal_area)

    @functools.cached_property
    def mass_ratio(self):
        """Eps = m_c / (m_c + m_iae)."""
        return self.cargo_mass / (self.cargo_mass + self.full_open_included_mass)

    @functools.cached_property
    def model_equilibrium_speed(self):
        """V_e = sqrt(g eps S_De) from the model's own S_De and eps, in m/s."""
        return math.sqrt(self.gravity * self.mass_ratio * self.penetration)

    @property
    def equilibrium_test_speed(self):
        """V_e used by the equilibrium test: ``equilibrium_speed`` or the model value (D7)."""
        if self.equilibrium_speed is None:
            return self.model_equilibrium_speed
        return self.equilibrium_speed

    @functools.cached_property
    def terminal_speed(self):
        """Steady descent speed sqrt(2 (m_c + m'_p) g / (rho (C_Dp S0 + C_Dc S_c))), in m/s."""
        weight = (self.cargo_mass + self.canopy_mass) * self.gravity
        area = self.canopy_drag_coefficient * self.nominal_area + self.cargo_drag_area
        if area == 0.0:
            return math.inf if weight > 0.0 else math.nan  # no drag at all: no steady descent
        return math.sqrt(2.0 * weight / (self.air_density * area))

    @property
    def dimensionless_line_length(self):
        """L = l / S_De."""
        return self.line_length / self.penetration


def _scaled(spec, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        low, high = spec.low / spec.imperial, spec.high / spec.imperial
        lo = '[' if spec.low_closed else '('
        hi = ']' if spec.high_closed else ')'
        raise InvalidConfigError(spec.symbol, value, spec.imperial_unit,
                                 f'a finite number in {lo}{low:g}, {high:g}{hi} '
                                 f'{spec.imperial_unit}'.rstrip())
    return float(value) * spec.imperial
