"""A wind tabulated against altitude (a sounding), interpolated by the kernel."""

from .base import finite, WindModel
from .profile_file import read_profile_rows, wind_from_direction
from .. import state as layout
from ..errors import InvalidConfigError


class ProfileWind(WindModel):
    """
    Horizontal wind tabulated against altitude above the ground.

    East and north components are interpolated linearly in altitude between rows (components,
    not speed and direction: a veering wind passes through the chord, never a spurious calm
    unless the table says so) and held at the first or last row outside the table.
    """

    def __init__(self, rows):
        """
        Tabulate a profile.

        :param rows: (altitude_m, east_mps, north_mps) triples, altitudes strictly increasing.
        """
        table = []
        for i, row in enumerate(rows, start=1):
            try:
                altitude, east, north = row
            except (TypeError, ValueError):
                raise InvalidConfigError(f'wind profile row {i}', row, '',
                                         '(altitude_m, east_mps, north_mps)') from None
            altitude = finite(f'wind profile row {i} altitude_m', altitude, 'm')
            east = finite(f'wind profile row {i} east_mps', east, 'm/s')
            north = finite(f'wind profile row {i} north_mps', north, 'm/s')
            if table and altitude <= table[-1][0]:
                raise InvalidConfigError(
                    f'wind profile row {i} altitude_m', altitude, 'm',
                    f'> {table[-1][0]!r} (the previous row): rows sorted by altitude')
            table.append((altitude, east, north))
        if not table:
            raise InvalidConfigError('wind profile', [], '', 'at least one row')
        self.rows = tuple(table)
        self._z = [r[0] for r in table]
        self._e = [r[1] for r in table]
        self._n = [r[2] for r in table]

    @classmethod
    def from_speed_direction(cls, rows):
        """Tabulate (altitude_m, speed_mps, from_deg) rows (meteorological direction)."""
        table = []
        for i, (altitude, speed, from_deg) in enumerate(rows, start=1):
            speed = finite(f'wind profile row {i} speed_mps', speed, 'm/s')
            from_deg = finite(f'wind profile row {i} from_deg', from_deg, 'deg')
            if speed < 0.0:
                raise InvalidConfigError(f'wind profile row {i} speed_mps', speed, 'm/s', '>= 0')
            table.append((altitude, *wind_from_direction(speed, from_deg)))
        return cls(table)

    @classmethod
    def from_file(cls, path):
        """
        Read a profile from a CSV or YAML file (chosen by the suffix: .csv, .yaml or .yml).

        CSV: a header ``altitude_m,east_mps,north_mps`` or ``altitude_m,speed_mps,from_deg``
        (other columns are ignored), one row per altitude; blank lines and lines starting with
        ``#`` are skipped. YAML: a list of mappings with the same keys, or ``{rows: [...]}``.

        :raises WindFileError: naming the file and the row, for anything it cannot use.
        """
        return cls(read_profile_rows(path))

    def terms(self, steady_only=False):
        """Return the table as one profile term (:data:`..state.WIND_PROFILE`)."""
        return [(layout.WIND_PROFILE, [float(len(self.rows))] + self._z + self._e + self._n)]

    def __repr__(self):
        """Show the table's extent."""
        return (f'ProfileWind({len(self.rows)} rows, {self._z[0]!r} m to '
                f'{self._z[-1]!r} m)')
