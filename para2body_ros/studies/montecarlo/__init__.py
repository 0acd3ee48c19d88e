"""
``montecarlo``: N drops of one configuration with dispersed inputs, flown to the ground.

Each drop draws its dispersed inputs (:mod:`..dispersions`) from its own generator of the
master seed, so drop i is the same drop however the run is split (:mod:`.plan`); the drops are
flown from release to the ground by the vectorised spatial batch engine in chunks
(:mod:`.flight`), on local worker processes or on a Dask cluster (:mod:`..cluster`), and the
results stream to the output files chunk by chunk, in drop order (:mod:`.outputs`).
:mod:`.statistics` gives the mean point of impact, the CEP50/CEP95 about the target and about
the mean point, the 1/2/3-sigma ellipses and the percentiles of the loads; :mod:`.plots` draws
them; :mod:`.cli` is the command line. doc/studies.md, "montecarlo"; doc/physics.md, "Monte
Carlo: dispersions and statistics".
"""

from .cli import build_parser, main

# bench/bench_montecarlo.py times the single-case path with these three.
from .flight import (  # noqa: F401
    _config_of,
    _ensemble,
    _turbulence,
    Chunk,
    chunk_bounds,
    columns,
    dask_client,
    DaskError,
    default_chunk_size,
    fly,
    RESULT_COLUMNS,
    run_chunk,
    run_dask,
    run_local,
    WIDEST_CHUNK,
)
from .outputs import geojson, geojson_features, write_geojson
from .plan import (
    check,
    DEFAULT_DROP_ZONE,
    DEFAULT_DT,
    DEFAULT_RELEASE_ALTITUDE,
    draw,
    MAX_DROPS,
    nominal_value,
    Plan,
    stage_nominal,
    STATUSES,
    TURBULENCE_WINDOW_S,
)
from .plots import plot
from .statistics import (
    Accumulator,
    cep,
    ellipse,
    ELLIPSE_SIGMAS,
    format_summary,
    LOAD_PERCENTILES,
    LOADS,
    summarize,
    summary_of,
)
from .. import drops

__all__ = [
    'Accumulator', 'build_parser', 'cep', 'check', 'Chunk', 'chunk_bounds', 'columns',
    'dask_client', 'DaskError', 'default_chunk_size', 'DEFAULT_DROP_ZONE', 'DEFAULT_DT',
    'DEFAULT_RELEASE_ALTITUDE', 'draw', 'drops', 'ELLIPSE_SIGMAS', 'ellipse', 'fly',
    'format_summary', 'geojson', 'geojson_features', 'LOAD_PERCENTILES', 'LOADS', 'main',
    'MAX_DROPS', 'nominal_value', 'Plan', 'plot', 'RESULT_COLUMNS', 'run_chunk', 'run_dask',
    'run_local', 'stage_nominal', 'STATUSES', 'summarize', 'summary_of',
    'TURBULENCE_WINDOW_S', 'WIDEST_CHUNK', 'write_geojson',
]
