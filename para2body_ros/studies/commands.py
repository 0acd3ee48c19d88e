"""
The console scripts of the studies: each stops on SIGINT or SIGTERM with one line from its start.

A command's own ``main`` handles the signals during its run (its outputs removed, its workers
stopped); these entry points also cover the import of its modules (numpy, the engines: most
of a second), so a Ctrl-C then is the same one line and exit 130, not a traceback, and a
signal after the command is done changes nothing. Standard library only until the command's
module is imported.
"""

import importlib
import signal

from .. import cli


def _run(module, prog):
    # Once the command is done it exits with its code: a signal then changes nothing (no
    # traceback of the interpreter's shutdown, no other exit code).
    with cli.interruptible(after=signal.SIG_IGN):
        try:
            return importlib.import_module(module).main()
        except cli.Interrupted as stop:
            return cli.stopped(prog, stop)


def carp():
    """Run ``carp`` (:func:`.carp.main`)."""
    return _run('para2body_ros.studies.carp', 'carp')


def figures():
    """Run ``figures`` (:func:`.figures.main`)."""
    return _run('para2body_ros.studies.figures', 'figures')


def montecarlo():
    """Run ``montecarlo`` (:func:`.montecarlo.cli.main`)."""
    return _run('para2body_ros.studies.montecarlo.cli', 'montecarlo')


def optimize():
    """Run ``optimize`` (:func:`.optimize.main`)."""
    return _run('para2body_ros.studies.optimize', 'optimize')


def sweep():
    """Run ``sweep`` (:func:`.sweep.main`)."""
    return _run('para2body_ros.studies.sweep', 'sweep')
