"""
Unit conversions between the report's imperial units and SI.

The report (TR 69-80-AD) works in ft, slug, s and lbf with g = 32.174 ft/s^2 and a constant
sea-level density of 0.002377 slug/ft^3. The core works in SI; these exact factors convert the
report's inputs once, at load, and its outputs for comparison with the printed figures.
"""

FT = 0.3048
"""Metres per foot (exact)."""

LBF = 4.4482216152605
"""Newtons per pound-force (exact)."""

SLUG = LBF / FT
"""Kilograms per slug (1 slug = 1 lbf s^2 / ft)."""

G_REPORT = 32.174 * FT
"""The report's gravity, 32.174 ft/s^2, in m/s^2."""

RHO_REPORT = 0.002377 * SLUG / FT**3
"""The report's constant air density, 0.002377 slug/ft^3, in kg/m^3."""

LBF_PER_FT = LBF / FT
"""Newtons per metre in one lbf/ft (line stiffness)."""
