"""
The nodes' command line: ``--help`` before ROS starts, and rcl's errors on one line.

``sim_node`` and ``carp_release`` take no options of their own but ``--help``; everything else
belongs after ``--ros-args``. rcl reports a bad argument or params file as a multi-line text with
its own source locations; :func:`one_line` makes it the one line a user can act on.
"""

import re
import sys

import rclpy

_PARAMS_FILE_ERROR = re.compile(
    r"Couldn't parse params file: '--params-file (?P<path>.*?)'\. Error: (?P<error>.*?)"
    r'(?:, at [^ ]+:\d+)*$')


def wants_help(argv):
    """Return whether the non-ROS part of ``argv`` (program name excluded) asks for help."""
    for arg in argv:
        if arg == '--ros-args':
            return False
        if arg in ('-h', '--help'):
            return True
    return False


def one_line(exc):
    """Return an exception's text on one line, without rcl's source locations."""
    text = ' '.join(str(exc).split())
    found = _PARAMS_FILE_ERROR.search(text)
    if found:
        return f"cannot read the params file '{found['path']}': {found['error']}"
    return re.sub(r', at /[^ ]+:\d+', '', text)


def check(prog, argv, usage):
    """
    Handle ``--help`` and arguments outside ``--ros-args`` before ROS starts.

    :param prog: the node's name, which starts every error line.
    :param argv: the whole command line, program name first.
    :param usage: the text ``--help`` prints.
    :returns: the exit code when the program must stop now (0 after the usage, 2 for a bad
        command line, the error printed on one line), else ``None``.
    """
    if wants_help(argv[1:]):
        print(usage, end='')
        return 0
    try:
        extra = rclpy.utilities.remove_ros_args(argv)[1:]
    except Exception as exc:  # noqa: BLE001 - rcl's argument parser: any failure is the input
        print(f'{prog}: error: {one_line(exc)}', file=sys.stderr)
        return 2
    if extra:
        print(f'{prog}: error: unrecognized arguments: {" ".join(extra)} (ROS arguments go '
              f'after --ros-args; see {prog} --help)', file=sys.stderr)
        return 2
    return None
