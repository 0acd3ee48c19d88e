"""
Winds as the flight kernel's data: each drop's wind slots, its term list, tables and histories.

:class:`WindData` writes the terms of a wind model (:meth:`.base.WindModel.terms`) into a drop's
parameter row (:data:`..state.PARAMETERS`) and the shared values the kernel reads; the kernel
evaluates them inside its step (:func:`..kernel.air`).
"""

import numpy as np

from .. import state as layout

_WIND_FIELDS = ('windy', 'profile', 'constant', 'shear', 'shear_term', 'gust', 'gust_term',
                'dryden', 'dryden_term', 'wind_first', 'wind_count')


class WindData:
    """
    The kernel's form of the winds of one drop or many: slots, term lists, tables, histories.

    :meth:`add` writes a model into a drop's parameter row: the first term of each kind into
    its slot (:data:`..state.SLOTS`; constant terms add up in theirs), the tables into the
    values, any further term into the term list; :meth:`arrays` gives ``(kinds, starts,
    values)`` for the kernel. A gust history is stored once however many drops read it, each
    at its own time offset.
    """

    def __init__(self):
        self.kinds = []
        self.starts = []
        self._chunks = []
        self._size = 0
        self._histories = {}

    def put(self, values):
        """Append floats to the values; return where they start."""
        start = self._size
        chunk = np.asarray(values, dtype=float)
        self._chunks.append(chunk)
        self._size += chunk.size
        return start

    def history(self, model, until):
        """Return ``(start, samples)`` of ``model``'s gust history in the values, stored once."""
        key = id(model)
        if key not in self._histories:
            history = model.history(until)
            self._histories[key] = (model, self.put(history), history.size // 3)
        _, start, samples = self._histories[key]
        return start, samples

    def add(self, model, row, until=0.0, steady_only=False, offset=0.0):
        """
        Write the terms of ``model`` (``None``: still air) into the parameter row ``row``.

        :param until: the latest sim time the drop flies to, s (gust histories cover it).
        :param offset: a time offset added to the Dryden terms' own (a member's place in the
            shared history), s.
        """
        P = layout.PARAMETERS
        for name in _WIND_FIELDS:
            row[P[name]:P[name] + (3 if name == 'constant' else 5 if name == 'shear_term'
                                   else 6 if name == 'gust_term'
                                   else 8 if name == 'dryden_term' else 1)] = 0.0
        row[P['profile']] = -1.0
        extra = []
        for term in ([] if model is None else model.terms(steady_only)):
            kind, values = term[0], list(term[1])
            if kind == layout.WIND_DRYDEN:
                values[7] += offset
                values[0], values[1] = self.history(term[2], until + values[7])
            row[P['windy']] = 1.0
            if kind == layout.WIND_CONSTANT:
                row[P['constant']:P['constant'] + 3] += values
            elif kind == layout.WIND_PROFILE and row[P['profile']] < 0.0:
                row[P['profile']] = self.put(values)
            elif kind in (layout.WIND_POWER, layout.WIND_LOG) and not row[P['shear']]:
                row[P['shear']] = kind
                row[P['shear_term']:P['shear_term'] + 5] = values
            elif kind == layout.WIND_GUST and not row[P['gust']]:
                row[P['gust']] = 1.0
                row[P['gust_term']:P['gust_term'] + 6] = values
            elif kind == layout.WIND_DRYDEN and not row[P['dryden']]:
                row[P['dryden']] = 1.0
                row[P['dryden_term']:P['dryden_term'] + 8] = values
            else:
                extra.append((kind, values))
        row[P['wind_first']] = len(self.kinds)
        row[P['wind_count']] = len(extra)
        for kind, values in extra:
            self.kinds.append(kind)
            self.starts.append(self.put(values))

    def arrays(self):
        """Return ``(kinds, starts, values)``: int64, int64 and float64 arrays."""
        values = np.concatenate(self._chunks) if self._chunks else np.zeros(1)
        return (np.array(self.kinds, dtype=np.int64), np.array(self.starts, dtype=np.int64),
                values)


def hints_for(row):
    """Return the profile-row hints a drop's parameter row needs (two per table)."""
    return np.zeros(2 + 2 * int(row[layout.PARAMETERS['wind_count']]), dtype=np.int64)
