"""
Wind models: constant, altitude profile, boundary layer, Dryden turbulence, discrete gust.

A wind model gives ``velocity(altitude_m, t) -> (east, north, up)``: the velocity of the air
(where it moves to), m/s, in the drop zone's ENU frame (``map``), at ``altitude_m`` above the
drop-zone ground and sim time ``t`` (s). Models add up with ``+``. Each model is data for the
flight kernel: :meth:`WindModel.terms` lists its terms (:mod:`..state`), which the kernel
evaluates inside its step and which ``velocity`` evaluates here with the same code
(:func:`..kernel.air`). See doc/physics.md, "Beyond the report: wind and atmosphere".

One module per idea: :mod:`.base` (the model, sums, still and constant air), :mod:`.data` (the
kernel's form of a drop's winds), :mod:`.profile` (a sounding's table) and :mod:`.profile_file`
(reading one), :mod:`.boundary_layer` (power and log laws), :mod:`.dryden` (MIL-F-8785C's
scales, intensities and spectra) and :mod:`.turbulence` (seeded Dryden gust histories),
:mod:`.gust` (the 1-cosine gust), :mod:`.settings` (the node's wind settings as a model).
Everything is imported from here.
"""

from .base import CALM, CompositeWind, ConstantWind, WindModel
from .boundary_layer import BoundaryLayerWind
from .data import hints_for, WindData
from .dryden import (
    dryden_autocorrelation,
    dryden_parameters,
    dryden_psd,
    HIGH_ALTITUDE_FT,
    HIGH_ALTITUDE_SCALE_FT,
    HIGH_ALTITUDE_SIGMA_FTPS,
    KNOT,
    LOW_ALTITUDE_TOP_FT,
    LOWEST_SCALE_ALTITUDE_FT,
    MEDIUM_ALTITUDE_BOTTOM_FT,
    TURBULENCE_LEVELS,
    W20_HEIGHT_M,
    W20_KNOTS,
)
from .gust import DiscreteGust, GUST_SHAPES
from .profile import ProfileWind
from .profile_file import (
    MAX_PROFILE_BYTES,
    MAX_PROFILE_ROWS,
    read_profile_rows,
    wind_from_direction,
    WindFileError,
)
from .settings import build_wind
from .turbulence import DrydenTurbulence, make_turbulence, MAX_HISTORY_S

__all__ = [
    'BoundaryLayerWind', 'build_wind', 'CALM', 'CompositeWind', 'ConstantWind', 'DiscreteGust',
    'dryden_autocorrelation', 'dryden_parameters', 'dryden_psd', 'DrydenTurbulence',
    'GUST_SHAPES', 'HIGH_ALTITUDE_FT', 'HIGH_ALTITUDE_SCALE_FT', 'HIGH_ALTITUDE_SIGMA_FTPS',
    'hints_for', 'KNOT', 'LOW_ALTITUDE_TOP_FT', 'LOWEST_SCALE_ALTITUDE_FT', 'make_turbulence',
    'MAX_HISTORY_S', 'MAX_PROFILE_BYTES', 'MAX_PROFILE_ROWS', 'MEDIUM_ALTITUDE_BOTTOM_FT',
    'ProfileWind', 'read_profile_rows', 'TURBULENCE_LEVELS', 'W20_HEIGHT_M', 'W20_KNOTS',
    'wind_from_direction', 'WindData', 'WindFileError', 'WindModel',
]
