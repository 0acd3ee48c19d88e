"""
Studies over many configurations, on the physics core alone (no ROS).

:mod:`.scans` (parameter grids and params files), :mod:`.sweep`, :mod:`.drops` (drops to the
ground), :mod:`.figures` (the report's figures), :mod:`.optimize` (opening time of least
altitude loss), :mod:`.montecarlo` and :mod:`.dispersions` (landing dispersion), and what they
share: :mod:`.cluster` (chunks on local processes or Dask), :mod:`.streaming` (statistics in
bounded memory) and :mod:`.parquet` (the Parquet output).
"""
