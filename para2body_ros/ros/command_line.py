"""
The nodes' command line: ``--help`` before ROS starts, and rcl's errors on one line.

``sim_node`` and ``carp_release`` take no options of their own but ``--help``; everything else
belongs after ``--ros-args``. rcl reports a bad argument or params file as a multi-line text with
its own source locations; :func:`one_line` makes it the one line a user can act on.
"""

import os
import re
import sys

from para2body_ros import user_files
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


def params_files(argv):
    """Return the paths given to ``--params-file`` inside the ``--ros-args`` parts of argv."""
    paths, in_ros = [], False
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(argv):
            paths.append(argv[i + 1])
    return paths


def params_file_refusal(argv):
    """
    Return why a ``--params-file`` of argv cannot be given to rcl, or ``None``.

    rcl opens the file by name and reads it to its end: a FIFO would block the node before it
    starts, ``/dev/zero`` would never end. Each must be a regular file of at most
    :data:`~para2body_ros.user_files.MAX_DOCUMENT_BYTES` (the reader every file a user names
    goes through). A missing file is left to rcl, which names it.
    """
    for path in params_files(argv):
        if not os.path.exists(path):
            continue
        try:
            user_files.read_bytes(path, user_files.MAX_DOCUMENT_BYTES)
        except user_files.UserFileError as error:
            return f"cannot read the params file '{path}': {error.problem}"
    return None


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
    refusal = params_file_refusal(argv)  # before rcl parses the arguments (and opens them)
    if refusal is not None:
        print(f'{prog}: error: {refusal}', file=sys.stderr)
        return 2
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
