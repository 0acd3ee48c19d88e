"""
An executable of the package run in the test's own process, through its console-script entry.

Starting a program costs seconds in a ROS-wheels venv (the interpreter re-executes itself, then
imports rclpy or numpy); an argument error costs milliseconds. :func:`run_main` calls the entry
point ``setup.py`` declares for the executable, exactly as its console script does
(``sys.exit(main())`` with ``sys.argv`` of the script), and returns what a subprocess would
have given: the exit code, standard output and standard error, captured at the file
descriptors so that what C code writes (rcl's logging) is in them too. Each executable keeps
tests that start it for real; this is for the runs where a new process adds nothing.
"""

import contextlib
import importlib.metadata
import io
import os
import signal
import subprocess
import sys
import tempfile
import threading

from .env import DEFAULT_TIMEOUT_S, executable, make_ros_env, PACKAGE


def console_script(name):
    """
    Return the entry point (``main``) of the installed package's console script ``name``.

    :raises LookupError: if the package has no such executable.
    """
    entries = importlib.metadata.distribution(PACKAGE).entry_points
    found = [e for e in entries if e.group == 'console_scripts' and e.name == name]
    if not found:
        raise LookupError(f'{PACKAGE} has no console script {name!r}')
    return found[0].load()


class InProcessTimeout(BaseException):
    """
    An in-process run took longer than its timeout (raised by SIGALRM in the main thread).

    A ``BaseException``, as ``KeyboardInterrupt`` is: the program's own ``except Exception``
    must not take it for one of its errors.
    """


class InProcessResult(subprocess.CompletedProcess):
    """A finished in-process run whose ``str()`` shows command, exit code and output."""

    def __str__(self):
        """Return the command, exit code, stdout and stderr, for assertion messages."""
        return (f'command (in-process): {self.args}\nexit code: {self.returncode}\n'
                f'stdout:\n{self.stdout}\nstderr:\n{self.stderr}')

    def check(self, returncode=0):
        """
        Fail the test unless the run ended with ``returncode``.

        :param returncode: the expected exit code.
        :returns: this result, for chaining.
        """
        assert self.returncode == returncode, str(self)
        return self


@contextlib.contextmanager
def _captured():
    """Send fds 1 and 2, and ``sys.stdout``/``sys.stderr``, to two files; yield them."""
    files = [tempfile.TemporaryFile(), tempfile.TemporaryFile()]
    streams = (sys.stdout, sys.stderr)
    for stream in streams:
        stream.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        for fd, file in zip((1, 2), files):
            os.dup2(file.fileno(), fd)
        # Unbuffered text on the same open files: Python's and C's writes stay in order.
        sys.stdout, sys.stderr = (
            io.TextIOWrapper(io.FileIO(os.dup(fd), 'w'), encoding='utf-8',
                             errors='backslashreplace', write_through=True) for fd in (1, 2))
        yield files
    finally:
        for ours in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                ours.flush()
                ours.close()
        sys.stdout, sys.stderr = streams
        for fd, old in zip((1, 2), saved):
            os.dup2(old, fd)
            os.close(old)


@contextlib.contextmanager
def _deadline(timeout, cmd):
    """Interrupt the main thread with :class:`InProcessTimeout` after ``timeout`` s."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def expired(_signum, _frame):
        raise InProcessTimeout(f'timed out after {timeout} s (in-process): {cmd}')
    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_main(cmd, *, stdin_text=None, timeout=DEFAULT_TIMEOUT_S):
    """
    Run the package's executable ``cmd[0]`` with the arguments ``cmd[1:]`` in this process.

    ``sys.argv`` is ``[<the executable's path>, *cmd[1:]]`` as under its console script, the
    environment has ``AMENT_PREFIX_PATH`` as :func:`helpers.env.make_ros_env` gives it to a
    subprocess, standard input is ``stdin_text``; all three, and the SIGINT and SIGTERM
    handlers (which the nodes and the studies install), are put back afterwards.
    ``SystemExit`` and ``main``'s return value become the exit code as ``sys.exit(main())``
    makes them. The working directory is the caller's (a test's temporary directory). A run
    still going after ``timeout`` s is interrupted (SIGALRM; where a refusal regressed into
    the work it should have refused) and the test fails.

    :returns: an :class:`InProcessResult` (``returncode``, ``stdout``, ``stderr``, ``check()``).
    """
    cmd = [str(c) for c in cmd]
    main = console_script(cmd[0])
    saved_argv, saved_stdin = sys.argv, sys.stdin
    saved_path = os.environ.get('AMENT_PREFIX_PATH')
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    sys.argv = [str(executable(cmd[0])), *cmd[1:]]
    sys.stdin = io.StringIO(stdin_text or '')
    os.environ['AMENT_PREFIX_PATH'] = make_ros_env()['AMENT_PREFIX_PATH']
    try:
        with _captured() as (out, err):
            try:
                with _deadline(timeout, cmd):
                    code = main()
            except SystemExit as stop:
                code = stop.code
            if code is None:
                code = 0
            elif not isinstance(code, int):  # sys.exit('text'): printed, exit status 1
                print(code, file=sys.stderr)
                code = 1
    finally:
        sys.argv, sys.stdin = saved_argv, saved_stdin
        if saved_path is None:
            os.environ.pop('AMENT_PREFIX_PATH', None)
        else:
            os.environ['AMENT_PREFIX_PATH'] = saved_path
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
    texts = []
    for file in (out, err):
        file.seek(0)
        texts.append(file.read().decode('utf-8', errors='backslashreplace'))
        file.close()
    return InProcessResult(cmd, code, *texts)
