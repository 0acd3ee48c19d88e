"""
A Parquet table written chunk by chunk, one row group per chunk (pyarrow, imported here only).

For runs too large for CSV: pandas, Dask and pyarrow read the file natively, column by column.
Each column has one type (``int``, ``float``, ``string`` or ``bool``); ``None`` is null.
"""

from ..errors import Para2BodyError

TYPES = ('int', 'float', 'string', 'bool')
"""The column kinds of :class:`ParquetTable`."""


class ParquetUnavailableError(Para2BodyError, RuntimeError):
    """pyarrow cannot be imported; the message is one line."""


class ParquetTable:
    """A Parquet file on an open binary stream: a schema, then row groups, then the footer."""

    def __init__(self, stream, columns):
        """
        Start the file on ``stream`` with ``columns``, ``[(name, kind)]`` (kind in TYPES).

        :raises ParquetUnavailableError: when pyarrow cannot be imported.
        """
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError as error:
            raise ParquetUnavailableError(f'Parquet needs the pyarrow package: {error}') from None
        types = {'int': pa.int64(), 'float': pa.float64(), 'string': pa.string(),
                 'bool': pa.bool_()}
        self._pa = pa
        self.stream = stream
        self.schema = pa.schema([pa.field(name, types[kind]) for name, kind in columns])
        self.writer = pq.ParquetWriter(stream, self.schema)

    def write(self, records):
        """Write the dicts ``records`` as one row group (their keys: the columns; none: null)."""
        if not records:
            return
        data = {name: [r.get(name) for r in records] for name in self.schema.names}
        table = self._pa.Table.from_pydict(data, schema=self.schema)
        self.writer.write_table(table, row_group_size=len(records))

    def flush(self):
        """Flush the stream (a row group is complete once written)."""
        self.stream.flush()

    def close(self):
        """Write the footer and close the stream."""
        try:
            self.writer.close()
        finally:
            self.stream.close()

    def abort(self):
        """Close the writer of a file that will be thrown away (quietly; the stream stays)."""
        try:
            self.writer.close()
        except Exception:  # noqa: BLE001 - a file being discarded: any failure is moot
            pass
