"""
Statistics of many drops in bounded memory: mergeable moments and exact order statistics.

A Monte Carlo run streams its drops chunk by chunk; the client must not hold them all. Two
tools make its summary from the stream, numerically the same as from all drops in memory:

- :class:`PointMoments`: count, mean and co-moment matrix of 2-D points, merged chunk by chunk
  (Chan, Golub and LeVeque's pairwise update), for the mean point of impact and the covariance
  of the ellipses;
- :class:`Spool`: the few per-drop figures the order statistics need, appended chunk by chunk
  to raw float64 files in a temporary folder and read back in blocks; :func:`percentiles` finds
  exact percentiles of a re-readable stream of blocks in a fixed number of bins per pass (a
  histogram pass finds the bin holding each wanted rank, a second pass collects that bin's
  values and selects among them, a bin too full is split again), so memory is bounded by the
  block and bin sizes whatever the number of drops. The percentiles are numpy's ``linear``
  method, bit for bit (``test/test_montecarlo.py``).
"""

import math
import os
import tempfile

import numpy as np

from ..errors import Para2BodyError

BLOCK = 1 << 16
"""Values read back from a spooled column at a time."""

BINS = 4096
"""Bins of each histogram pass of :func:`percentiles`."""

COLLECT = 1 << 17
"""A bin with at most this many values is collected and selected in memory, else split."""


class PointMoments:
    """Count, mean and co-moment matrix of 2-D points, updated chunk by chunk."""

    def __init__(self):
        """Start with no points."""
        self.n = 0
        self.mean = np.zeros(2)
        self.comoment = np.zeros((2, 2))

    def add(self, points):
        """Take the points ``points`` (2, k) of one chunk."""
        points = np.asarray(points, dtype=float)
        k = points.shape[1]
        if not k:
            return
        mean = points.mean(axis=1)
        d = points - mean[:, None]
        comoment = d @ d.T
        n = self.n + k
        delta = mean - self.mean
        self.mean = self.mean + delta * (k / n)
        self.comoment = self.comoment + comoment + np.outer(delta, delta) * (self.n * k / n)
        self.n = n

    @property
    def covariance(self):
        """Return the 2 x 2 sample covariance, as numpy's ``cov`` (n - 1 in the denominator)."""
        return self.comoment / (self.n - 1)


def _virtual_index(n, p):
    """Return numpy's ``linear`` virtual index (n - 1) q of percentile ``p`` of n values."""
    return (n - 1) * float(np.true_divide(p, 100))


def _lerp(a, b, t):
    """Interpolate as numpy's percentile does (from the nearer end), bit for bit."""
    d = b - a
    return b - d * (1 - t) if t >= 0.5 else a + d * t


def percentile_ranks(n, p):
    """Return the 0-based ranks ``(below, above)`` percentile ``p`` of n values interpolates."""
    v = _virtual_index(n, p)
    below = min(int(math.floor(v)), n - 1)
    return below, min(below + 1, n - 1)


def percentiles(blocks, n, wanted, low, high):
    """
    Return ``{p: value}``: numpy's ``linear`` percentiles ``wanted`` of a stream of values.

    :param blocks: a callable returning a fresh iterator over the values in float64 blocks
        (the same values in the same order each time: it is read once per pass).
    :param n: the number of values; ``low`` and ``high`` their minimum and maximum.
    """
    ranks = set()
    for p in wanted:
        ranks.update(percentile_ranks(n, p))
    values = order_statistics(blocks, sorted(ranks), n, low, high)
    out = {}
    for p in wanted:
        v = _virtual_index(n, p)
        below, above = percentile_ranks(n, p)
        t = v - math.floor(v) if below < n - 1 else 0.0
        out[p] = _lerp(values[below], values[above], t)
    return out


class _Window:
    """The values of a stream in one bin of each of a chain of histograms, and their ranks."""

    def __init__(self, levels, offset, count, low, high, ranks):
        self.levels = levels  # [(low, high, bin)]: the bins the values fell in, outermost first
        self.offset = offset  # the values below the window
        self.count = count
        self.low, self.high = low, high  # the window's least and greatest value
        self.ranks = ranks

    def members(self, x):
        """Return the values of block ``x`` in the window."""
        for low, high, index in self.levels:
            x = x[_bin_of(x, low, high) == index]
        return x


def _bin_of(x, low, high):
    """Return the histogram bin (0 to BINS - 1) of each value of ``x`` in [low, high]."""
    scale = BINS / (high - low)
    return np.minimum(((x - low) * scale).astype(np.int64), BINS - 1)


def _splittable(w):
    return math.isfinite(BINS / (w.high - w.low))


def order_statistics(blocks, ranks, n, low, high):
    """
    Return ``{rank: value}``: the values of 0-based ``ranks`` in the sorted stream of n values.

    Each pass reads the stream once: a window of at most :data:`COLLECT` values is collected
    and partitioned; a larger one is histogrammed into :data:`BINS` bins (with each bin's least
    and greatest value), and each wanted rank continues in its bin. A window whose values are
    all equal needs no pass.
    """
    out = {}
    windows = [_Window([], 0, n, low, high, list(ranks))]
    while windows:
        for w in [w for w in windows if w.low == w.high]:
            out.update(dict.fromkeys(w.ranks, w.low))
        windows = [w for w in windows if w.low != w.high]
        if not windows:
            break
        # A window too narrow to split (its width rounds the bin scale to infinity) is
        # collected whatever its size.
        small = [w for w in windows if w.count <= COLLECT or not _splittable(w)]
        large = [w for w in windows if w.count > COLLECT and _splittable(w)]
        kept = {id(w): [] for w in small}
        counts = {id(w): np.zeros(BINS, dtype=np.int64) for w in large}
        lows = {id(w): np.full(BINS, np.inf) for w in large}
        highs = {id(w): np.full(BINS, -np.inf) for w in large}
        for x in blocks():
            for w in small:
                kept[id(w)].append(w.members(x))
            for w in large:
                m = w.members(x)
                index = _bin_of(m, w.low, w.high)
                counts[id(w)] += np.bincount(index, minlength=BINS)
                np.minimum.at(lows[id(w)], index, m)
                np.maximum.at(highs[id(w)], index, m)
        for w in small:
            values = np.concatenate(kept[id(w)]) if kept[id(w)] else np.zeros(0)
            local = sorted({r - w.offset for r in w.ranks})
            values.partition(local)
            for r in w.ranks:
                out[r] = float(values[r - w.offset])
        following = []
        for w in large:
            cumulative = np.concatenate(([0], np.cumsum(counts[id(w)])))
            by_bin = {}
            for r in w.ranks:
                b = int(np.searchsorted(cumulative, r - w.offset, side='right')) - 1
                by_bin.setdefault(b, []).append(r)
            for b, rs in by_bin.items():
                following.append(_Window(
                    w.levels + [(w.low, w.high, b)], w.offset + int(cumulative[b]),
                    int(counts[id(w)][b]), float(lows[id(w)][b]), float(highs[id(w)][b]), rs))
        windows = following
    return out


class SpoolError(Para2BodyError):
    """The temporary folder cannot hold the spooled figures (full, or not writable)."""

    def __init__(self, folder, error):
        """Name the folder (``TMPDIR``) and the error."""
        reason = getattr(error, 'strerror', None) or str(error)
        super().__init__(f"the temporary folder {folder!r} (TMPDIR) cannot hold the run's "
                         f'spooled figures: {reason} (set TMPDIR to a folder with room)')


class Spool:
    """
    Per-drop figures appended chunk by chunk to raw float64 files; read back in blocks.

    Each column keeps its count, minimum and maximum as it grows. The files live in a
    temporary folder (``TMPDIR``) removed by :meth:`close`; a write or read there that fails
    (a full TMPDIR) raises :class:`SpoolError`, which names that folder.
    """

    def __init__(self, names):
        """Start an empty column of each of ``names``."""
        self.names = list(names)
        self.files = {}
        try:
            self.folder = tempfile.TemporaryDirectory(prefix='para2body-spool-')
        except OSError as error:
            raise SpoolError(tempfile.gettempdir(), error) from None
        try:
            for name in self.names:
                self.files[name] = open(os.path.join(self.folder.name, name), 'w+b')
        except OSError as error:
            self.close()
            raise SpoolError(os.path.dirname(self.folder.name), error) from None
        self.count = dict.fromkeys(self.names, 0)
        self.low = dict.fromkeys(self.names, math.inf)
        self.high = dict.fromkeys(self.names, -math.inf)

    def append(self, name, values):
        """Append ``values`` (float64) to column ``name``."""
        values = np.ascontiguousarray(values, dtype=np.float64)
        if not values.size:
            return
        stream = self.files[name]
        try:
            stream.seek(0, os.SEEK_END)
            stream.write(values.tobytes())
        except OSError as error:
            raise SpoolError(os.path.dirname(self.folder.name), error) from None
        self.count[name] += values.size
        self.low[name] = min(self.low[name], float(values.min()))
        self.high[name] = max(self.high[name], float(values.max()))

    def blocks(self, name, size=BLOCK):
        """Yield column ``name`` in blocks of at most ``size`` values, in order."""
        stream = self.files[name]
        try:
            stream.flush()
            stream.seek(0)
        except OSError as error:
            raise SpoolError(os.path.dirname(self.folder.name), error) from None
        while True:
            data = stream.read(8 * size)
            if not data:
                break
            yield np.frombuffer(data, dtype=np.float64)
        stream.seek(0, os.SEEK_END)

    def zipped(self, names, size=BLOCK):
        """Yield tuples of blocks of columns ``names`` (of equal counts), side by side."""
        yield from zip(*(self.blocks(name, size) for name in names))

    def close(self):
        """Remove the files (quietly: what a full folder could not write is lost anyway)."""
        for stream in self.files.values():
            try:
                stream.close()
            except OSError:
                pass
        self.folder.cleanup()
