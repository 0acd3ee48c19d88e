"""The environment of subprocesses started by the tests, as a user's shell would have it."""

import os
from pathlib import Path
import sys

# Startup allowance: every Python start in a ROS-wheels venv re-executes itself once
# (ros_wheels_bootstrapper sets LD_LIBRARY_PATH), and rclpy imports are slow on 2 cores.
DEFAULT_TIMEOUT_S = 120.0

VENV_BIN = Path(sys.executable).parent


def make_ros_env(**overrides):
    """
    Return a copy of ``os.environ`` for a subprocess, as a user's shell would have it.

    ``AMENT_PREFIX_PATH`` gets ``sys.prefix`` prepended (the README's pip-venv set-up), and the
    bootstrapper's guard variable is dropped, so a child Python re-executes itself with the
    library path of its own venv exactly as when started from a shell.

    :param overrides: variables to set; a value of ``None`` removes the variable.
    :returns: the environment, a new dict.
    """
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.insert(0, sys.prefix)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes)
    for name, value in overrides.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = str(value)
    return env
