"""
The nodes' command line: ``--help`` before ROS starts, rcl's errors on one line, the run.

``sim_node`` and ``carp_release`` take no options of their own but ``--help``; everything else
belongs after ``--ros-args``. rcl reports a bad argument or params file as a multi-line text with
its own source locations; :func:`one_line` makes it the one line a user can act on. Both nodes'
``main`` is :func:`run_node`: every refusal before the node runs is one line, ``<prog>: error:
...``, exit status 2; SIGINT and SIGTERM stop it cleanly.
"""

import os
import re
import signal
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


class _Stop:
    """SIGINT/SIGTERM of :func:`run_node`: the first signal asks for a clean shutdown."""

    def __init__(self, on_signal):
        self.signal = None
        self.node = None
        self._on_signal = on_signal

    def install(self):
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._handle)

    def _handle(self, signum, _frame):
        # Runs in the main thread between two bytecodes: only set flags here. A second signal
        # terminates at once (a run log can then be repaired with `recover`).
        self.signal = signum
        if self.node is not None and self._on_signal is not None:
            self._on_signal(self.node)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def run_node(prog, args, usage, make_node, refusals, *, on_signal=None, done=None,
             finish=None):
    """
    Run a node from the command line until a signal, or until it is done; return the exit code.

    ``--help`` and the command line are checked before ROS starts (:func:`check`). rclpy's own
    signal handlers are not installed (they invalidate the context while a callback may still
    be publishing): the first SIGINT or SIGTERM stops the executor between two callbacks, a
    second one ends the process at once.

    :param prog: the node's name, which starts every error line.
    :param args: the command line, program name first (``sys.argv`` when ``None``).
    :param usage: the text ``--help`` prints.
    :param make_node: ``make_node()`` returns the node, once rclpy is initialised.
    :param refusals: ``[(exception classes, text)]``: a start-up error of these classes ends
        the program with ``<prog>: error: <text(error)>``, exit status 2.
    :param on_signal: ``on_signal(node)``, called by the first signal (only set flags there).
    :param done: ``done(node)``: whether the node is done (checked after each callback).
    :param finish: ``finish(node)`` before the node is destroyed: ``False`` makes the exit
        status 1 (something the node had to save is incomplete).
    :returns: 0; 1 when ``finish`` says so; 2 for a refused command line or start-up.

    A node with a ``guard`` (:class:`~.guards.InputGuard`) is spun by :func:`.guards.spin`: an
    exception that escapes a callback is logged and counted there, never the end of the node.
    """
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    argv = list(sys.argv if args is None else args)
    stop_now = check(prog, argv, usage)
    if stop_now is not None:
        return stop_now
    stop = _Stop(on_signal)
    stop.install()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl reports a bad params file as RCLError
        print(f'{prog}: error: cannot start ROS with these arguments: {one_line(exc)}',
              file=sys.stderr)
        return 2
    try:
        node = make_node()
    except tuple(error for errors, _ in refusals for error in errors) as exc:
        text = next(text for errors, text in refusals if isinstance(exc, errors))
        print(f'{prog}: error: {text(exc)}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    stop.node = node
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    clean = True

    def stopped():
        return stop.signal is not None or (done is not None and done(node))
    try:
        guard = getattr(node, 'guard', None)
        if guard is not None:
            from para2body_ros.ros import guards
            guards.spin(executor, guard, until=stopped)
        while not stopped():  # (a node without a guard)
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if stop.signal is not None:
            node.get_logger().info(f'{signal.Signals(stop.signal).name}: shutting down')
        if finish is not None:
            clean = finish(node)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0 if clean else 1
