"""
The command-line parts the tools share: a parser whose errors are one line, and argument types.

Every refusal is one line, ``<prog>: error: <what>``, naming the value and the accepted range, exit
status 2 (doc/studies.md, "Outputs are whole or absent; exit codes"). Standard library only: no
ROS, no numpy, so a tool's ``--help`` and its argument errors cost nothing. The nodes' command line
(``sim_node``, ``carp_release``: ``--help`` before ROS starts, rcl's errors on one line, the run
and its signals) is here too, in :func:`check_node_arguments` and :func:`run_node`, which import
rclpy when they are called.
"""

import argparse
import contextlib
import math
import os
import re
import signal
import sys

from .limits import format_count, MAX_STEPS, MAX_WORK  # noqa: F401 - the one step budget

SHOWN_CHARS = 40
"""The longest echo of a bad value; longer ones are cut with their length given."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr, exit status 2."""

    def error(self, message):
        """Print ``<prog>: error: <message>`` on one line and exit 2."""
        self.exit(2, f'{self.prog}: error: {" ".join(str(message).split())}\n')


class DeprecatedAlias(argparse.Action):
    """
    An old spelling of an option, kept for one release: it sets the new option's value.

    Hidden from ``--help``; each use prints one note on stderr naming the spelling to use.
    Add it as ``add_argument(OLD, dest=NEW_DEST, type=..., action=DeprecatedAlias, use=NEW)``.
    """

    def __init__(self, option_strings, dest, *, use, note='', **kwargs):
        """Store into ``dest`` as the option ``use`` does (``note``: added to the message)."""
        kwargs.setdefault('help', argparse.SUPPRESS)
        super().__init__(option_strings, dest, **kwargs)
        self.use = use
        self.note = note

    def __call__(self, parser, namespace, values, option_string=None):
        """Set the value and print the one-line note."""
        note = f' ({self.note})' if self.note else ''
        print(f'{parser.prog}: note: {option_string} is deprecated and will be removed in the '
              f'next release: use {self.use}{note}', file=sys.stderr)
        setattr(namespace, self.dest, values)


def brief(text):
    """Return a value as the user wrote it, cut to :data:`SHOWN_CHARS` with its length given."""
    text = str(text).strip()
    if len(text) <= SHOWN_CHARS:
        return text
    return f'{text[:SHOWN_CHARS - 10]}... ({len(text)} characters)'


def shown(text):
    """Return :func:`brief` of a value in quotes, as ``repr`` quotes a short one."""
    text = str(text).strip()
    if len(text) <= SHOWN_CHARS:
        return repr(text)
    return f'{text[:SHOWN_CHARS - 10]!r}... ({len(text)} characters)'


def number(text, what='value'):
    """
    Return ``text`` as a finite float.

    :raises ValueError: a one-line message naming ``what`` and the text.
    """
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ValueError(f'{what} {shown(text)} is not a number') from None
    if not math.isfinite(value):
        raise ValueError(f'{what} {shown(text)} is not finite')
    return value


def positive_float(unit=''):
    """Return an argparse type: a finite number > 0 (``unit`` named in the accepted range)."""
    accepted = f'accepted (0, inf) {unit}'.rstrip()

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{shown(text)} is not a number: {accepted}')
        if not (value > 0.0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: {accepted}')
        return value
    parse.__name__ = 'positive number'
    return parse


def bounded_float(low, high, unit='', *, low_closed=False, high_closed=True):
    """
    Return an argparse type: a finite number in the range from ``low`` to ``high``.

    The range is open or closed at each end as ``low_closed`` and ``high_closed`` say (by
    default ``(low, high]``); ``unit`` is named in the accepted range.
    """
    lo, hi = '[' if low_closed else '(', ']' if high_closed else ')'
    accepted = f'accepted {lo}{low:g}, {high:g}{hi} {unit}'.rstrip()

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{shown(text)} is not a number: {accepted}')
        above = value >= low if low_closed else value > low
        below = value <= high if high_closed else value < high
        if not (above and below and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: {accepted}')
        return value
    parse.__name__ = 'number'
    return parse


step_size = positive_float('s')
"""The argparse type of an integration step (``--dt``), in s; see also :func:`check_steps`."""


def positive_int(text):
    """Argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{shown(text)} is not an integer: accepted 1 or more')
    if value < 1:
        raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: accepted 1 or more')
    return value


def integer_in(low, high):
    """Return an argparse type: an integer in ``[low, high]``."""
    accepted = f'accepted {low} to {high}'

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{shown(text)} is not an integer: {accepted}')
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: {accepted}')
        return value
    parse.__name__ = 'integer'
    return parse


def max_workers():
    """Return the most worker processes accepted: eight per CPU."""
    return 8 * (os.cpu_count() or 1)


def worker_count(text):
    """Argparse type: worker processes, 0 (one per CPU) to :func:`max_workers`."""
    accepted = f'accepted 0 (one per CPU) to {max_workers()} (8 per CPU)'
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{shown(text)} is not an integer: {accepted}')
    if not 0 <= value <= max_workers():
        raise argparse.ArgumentTypeError(f'{shown(text)} is out of range: {accepted}')
    return value


def check_steps(dt, t_end, configurations=1, t_end_name='t_end'):
    """
    Refuse a step whose runs cannot finish (:data:`MAX_STEPS` per run, :data:`MAX_WORK` in all).

    :param t_end_name: how the tool's user sets ``t_end`` (an option, or the fixed ``t_end``).
    :raises ValueError: naming the step, the step count and what is accepted.
    """
    if dt > t_end:
        raise ValueError(f'--dt {dt:g} s is longer than {t_end_name} {t_end:g} s: accepted '
                         f'(0, {t_end:g}] s')
    steps = t_end / dt
    shown_steps = format_count(math.ceil(steps)) if math.isfinite(steps) else 'inf'
    if not steps <= MAX_STEPS:
        raise ValueError(f'--dt {dt:g} s makes {shown_steps} steps to {t_end_name} {t_end:g} s: '
                         f'accepted at most {format_count(MAX_STEPS)} steps per run (--dt >= '
                         f'{t_end / MAX_STEPS:.3g} s, or a shorter {t_end_name})')
    total = steps * configurations
    if total > MAX_WORK:
        raise ValueError(f'{format_count(configurations)} configurations x {shown_steps} steps '
                         f'({t_end_name} {t_end:g} s / --dt {dt:g} s) = '
                         f'{format_count(math.ceil(total))} steps: accepted at most '
                         f'{format_count(MAX_WORK)} (a coarser --dt, a shorter {t_end_name} or '
                         'fewer configurations)')


def inclusive_range(start, stop, step, limit):
    """
    Return ``start, start + step, ...`` up to ``stop``, rounded to 12 significant digits.

    ``stop`` is included when it falls on a step, to 1e-9 of a step.

    :param limit: the most values accepted.
    :raises ValueError: for a step <= 0, ``stop < start`` or more than ``limit`` values.
    """
    if not step > 0.0:
        raise ValueError(f'step {step:g} is out of range: accepted > 0')
    if stop < start:
        raise ValueError(f'stop {stop:g} is below start {start:g}: accepted start <= stop')
    span = (stop - start) / step
    size = math.floor(span + 1e-9) + 1 if span <= limit else None
    if size is None or size > limit:
        if size is None:
            size = math.floor(span) + 1 if math.isfinite(span) else math.inf
        shown_size = format_count(size) if math.isfinite(size) else 'inf'
        raise ValueError(f'{shown_size} values (step {step:g}): accepted at most '
                         f'{format_count(limit)}')
    values = [float(f'{start + k * step:.12g}') for k in range(size)]
    if len(set(values)) < len(values):
        raise ValueError(f'step {step:g} is below the 12 significant digits of the values: '
                         f'accepted >= {abs(stop) * 1e-11:.3g}')
    return values


def bounds(text, with_step=False):
    """
    Parse ``LOW:HIGH`` (or, ``with_step``, ``LOW:HIGH[:STEP]``) with 0 < LOW < HIGH.

    :returns: ``[low, high]`` or ``[low, high, step]``.
    :raises argparse.ArgumentTypeError: naming the text and the accepted form.
    """
    form = 'LOW:HIGH[:STEP]' if with_step else 'LOW:HIGH'
    counts = (2, 3) if with_step else (2,)
    try:
        values = [float(v) for v in text.split(':')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{shown(text)} is not {form} in numbers')
    if len(values) not in counts or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'{shown(text)} is not {form}')
    if not 0.0 < values[0] < values[1]:
        raise argparse.ArgumentTypeError(f'{shown(text)}: accepted 0 < LOW < HIGH')
    if len(values) == 3 and values[2] <= 0.0:
        raise argparse.ArgumentTypeError(f'{shown(text)}: step {values[2]:g} is out of range: '
                                         'accepted > 0')
    return values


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
    from para2body_ros import user_files  # only here: the studies' --help reads no file
    for path in params_files(argv):
        if not os.path.exists(path):
            continue
        try:
            user_files.read_bytes(path, user_files.MAX_DOCUMENT_BYTES)
        except user_files.UserFileError as error:
            return f"cannot read the params file '{path}': {error.problem}"
    return None


def check_node_arguments(prog, argv, usage):
    """
    Handle a node's ``--help`` and arguments outside ``--ros-args`` before ROS starts.

    The nodes take no options of their own but ``--help``; everything else belongs after
    ``--ros-args``. rcl reports a bad argument or params file as a multi-line text with its own
    source locations; :func:`one_line` makes it the one line a user can act on.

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
    import rclpy.utilities  # only here: the other tools' command line needs no ROS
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


class _NodeStop:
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

    Both nodes' ``main`` (``sim_node``, ``carp_release``) is this function: every refusal
    before the node runs is one line, ``<prog>: error: ...``, exit status 2. ``--help`` and the
    command line are checked before ROS starts (:func:`check_node_arguments`); rclpy is
    imported here, not by the module, so that the studies' command lines import no ROS. rclpy's
    own signal handlers are not installed (they invalidate the context while a callback may
    still be publishing): the first SIGINT or SIGTERM stops the executor between two callbacks,
    a second one ends the process at once.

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

    A node with a ``guard`` (:class:`~.ros.guards.InputGuard`) is spun by
    :func:`.ros.guards.spin`: an exception that escapes a callback is logged and counted there,
    never the end of the node.
    """
    argv = list(sys.argv if args is None else args)
    stop_now = check_node_arguments(prog, argv, usage)
    if stop_now is not None:
        return stop_now
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    stop = _NodeStop(on_signal)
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

    def ended():
        return stop.signal is not None or (done is not None and done(node))
    try:
        guard = getattr(node, 'guard', None)
        if guard is not None:
            from para2body_ros.ros import guards
            guards.spin(executor, guard, until=ended)
        while not ended():  # (a node without a guard)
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


class Interrupted(KeyboardInterrupt):
    """
    SIGINT or SIGTERM stopped a command (see :func:`interruptible`).

    A ``KeyboardInterrupt``, not an error: no ``except Exception`` of the code it passes
    through takes it for a failed drop. The command prints one line and exits with
    :attr:`exit_code`.
    """

    def __init__(self, signum):
        """Name the signal ``signum``."""
        super().__init__(signum)
        self.signum = signum
        self.name = signal.Signals(signum).name

    @property
    def exit_code(self):
        """Return the shell's code of a process ended by the signal: 128 + its number."""
        return 128 + self.signum


@contextlib.contextmanager
def interruptible(after=None):
    """
    Raise :class:`Interrupted` in the main thread on SIGINT and SIGTERM, inside the block.

    The first signal raises; later ones are ignored while the command cleans up (its outputs
    removed, its workers stopped). On leaving, the handlers of before are restored, or
    ``after`` is installed for both (``signal.SIG_IGN``: a command about to exit). Outside the
    main thread (where no handler can be installed) the block runs as it is.
    """
    raised = []

    def handler(signum, frame):
        if raised:
            return
        raised.append(signum)
        raise Interrupted(signum)
    try:
        previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old if after is None else after)


def stopped(prog, stop, outputs=None):
    """
    Print the one line of a command stopped by a signal; return its exit code (130, 143).

    :param outputs: the run's :class:`~.studies.output_files.OutputSet`, to say what is left.
    """
    if outputs is not None and outputs.committed:
        left = ': its outputs were complete and are in place'
    elif outputs is not None and outputs.opened:
        left = ': no output written (nothing half-written is left)'
    else:
        left = ''
    print(f'{prog}: stopped by {stop.name}{left}', file=sys.stderr)
    return stop.exit_code
