"""
Output files that are whole or absent.

Every file a study writes (``montecarlo``'s table, summary, GeoJSON and plots, ``sweep``'s,
``optimize``'s and ``figures``' outputs) goes through an :class:`OutputSet`: each is written to
a temporary file beside it (``.<name>.<random>.part.<ext>``, same folder, so the last step is a
rename on one file system), and :meth:`OutputSet.commit` flushes, syncs and renames them all
into place once the run is complete, SIGINT and SIGTERM held off for those few renames. Until
then a file of that name that was there before is untouched; on any failure (an error, a full
disk, a lost Dask scheduler, a signal) :meth:`OutputSet.discard` removes the temporary files,
so a run leaves each of its outputs complete or not at all.

:func:`check_paths` refuses, before any work, an output that is the same file as an input or as
another output (symbolic and hard links resolved: two paths name one file when they resolve to
the same path or, for files that exist, the same device and inode), a folder, or a file that is
not regular (``/dev/null``, a FIFO): renaming over one of those would not write the file.
"""

import contextlib
import errno
import os
import signal
import tempfile

from .. import cli
from ..errors import Para2BodyError

FULL_DISK = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
"""The errors that say there is no room (no space, over quota, file too large)."""


class OutputError(Para2BodyError):
    """An output file cannot be created, written or put in place; the message is one line."""

    def __init__(self, option, path, error):
        """
        Describe the failed output.

        :param option: the option that names it (``--csv``).
        :param path: the path the user gave.
        :param error: the ``OSError`` (or a phrase).
        """
        self.option = option
        self.path = str(path)
        self.full_disk = getattr(error, 'errno', None) in FULL_DISK
        reason = getattr(error, 'strerror', None) or str(error)
        if self.full_disk:
            reason += f' (the disk of {os.path.dirname(os.path.abspath(self.path))!r} is full)'
        super().__init__(f'{option}: cannot write {self.path!r}: {reason}')


class PathClashError(Para2BodyError, ValueError):
    """An output path names an input, another output, a folder or a special file."""


def _identity(path):
    """Return what names one file: ``(st_dev, st_ino)`` if it exists, else its real path."""
    try:
        st = os.stat(path)
    except OSError:
        return ('path', os.path.realpath(path))
    return ('inode', st.st_dev, st.st_ino)


def check_paths(inputs, outputs):
    """
    Refuse outputs that would overwrite an input or each other, before any work.

    :param inputs: ``[(option, path)]`` of the files the run reads (``None`` paths skipped).
    :param outputs: ``[(option, path)]`` of the files it writes.
    :raises PathClashError: naming both options and paths, and what is accepted.
    """
    seen = {}
    for option, path in inputs:
        if path:
            seen.setdefault(_identity(path), ('input', option, path))
    for option, path in outputs:
        if not path:
            continue
        path = os.fspath(path)
        if os.path.isdir(path):
            raise PathClashError(f'{option} {path!r} is a folder: accepted a file name')
        if os.path.lexists(path) and os.path.exists(path) and not os.path.isfile(path):
            raise PathClashError(f'{option} {path!r} is not a regular file: accepted a new file '
                                 'or a regular file to replace')
        key = _identity(path)
        if key in seen:
            kind, other, other_path = seen[key]
            what = 'the input' if kind == 'input' else 'the output'
            accepted = ('an output that is no input' if kind == 'input'
                        else 'a different file for each output')
            raise PathClashError(f'{option} {path!r} is the same file as {what} {other} '
                                 f'{other_path!r}: accepted {accepted}')
        seen[key] = ('output', option, path)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


class _Pending:
    """One output: its temporary file beside the destination, and the stream open on it."""

    def __init__(self, option, path, mode, newline):
        self.option = option
        self.path = os.fspath(path)
        # A symbolic link is followed: the file it names is the one replaced.
        self.destination = os.path.realpath(self.path)
        folder, name = os.path.split(self.destination)
        stem, extension = os.path.splitext(name)
        try:
            fd, self.temporary = tempfile.mkstemp(prefix=f'.{stem}.', suffix=f'.part{extension}',
                                                  dir=folder)
        except OSError as error:
            if error.errno in (errno.ENOENT, errno.ENOTDIR, errno.EACCES, errno.EROFS,
                               errno.EPERM):
                error = f'no writable folder {folder!r} ({error.strerror})'
            raise OutputError(option, self.path, error) from None
        try:
            os.fchmod(fd, 0o666 & ~_umask())  # as open() would make it, not mkstemp's 0600
            self.stream = os.fdopen(fd, mode, newline=newline) if mode else None
            if self.stream is None:
                os.close(fd)
        except OSError as error:
            os.close(fd)
            self.remove()
            raise OutputError(option, self.path, error) from None

    def finish(self):
        """Close (flush) and sync the temporary file."""
        try:
            if self.stream is not None and not self.stream.closed:
                self.stream.close()
            fd = os.open(self.temporary, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as error:
            raise OutputError(self.option, self.path, error) from None

    def remove(self):
        """Close and remove the temporary file (quietly)."""
        stream = getattr(self, 'stream', None)
        if stream is not None:
            with contextlib.suppress(OSError, ValueError):
                stream.close()
        with contextlib.suppress(OSError):
            os.unlink(self.temporary)


class OutputSet:
    """
    The output files of one run, written whole or not at all (see the module's docstring).

    Use as a context manager: leaving it without :meth:`commit` (an error, a signal) discards
    every temporary file.
    """

    def __init__(self):
        """Start with no outputs."""
        self.pending = []
        self.folders = []
        self.cleanups = []
        self.opened = 0
        self.committed = False

    def __enter__(self):
        """Return the set."""
        return self

    def __exit__(self, *exc):
        """Discard what was not committed."""
        if not self.committed:
            self.discard()

    def __bool__(self):
        """Return whether there is any output."""
        return bool(self.pending)

    def stream(self, option, path, mode='w', newline=None):
        """
        Create the temporary file of the output ``path`` now and return a stream on it.

        Creating it first checks the folder before any work.

        :param mode: ``'w'`` or ``'wb'``; ``None`` for a file written by name (:meth:`place`).
        :raises OutputError: when the temporary file cannot be made.
        """
        pending = _Pending(option, path, mode, newline)
        self.pending.append(pending)
        self.opened += 1
        return pending.stream

    def folder(self, option, path):
        """
        Make the folder ``path`` of an output of several files (``--plots DIR``) if it is new.

        A folder made here and left empty is removed again by :meth:`discard`.

        :raises OutputError: when it cannot be made.
        """
        if os.path.exists(path) and not os.path.isdir(path):
            raise OutputError(option, path, 'it is a file, not a folder: accepted a folder, new '
                                            'or existing')
        made = []
        head = os.path.abspath(path)
        while not os.path.isdir(head):
            made.append(head)
            head = os.path.dirname(head)
        try:
            os.makedirs(path, exist_ok=True)
        except OSError as error:
            raise OutputError(option, path, error) from None
        self.folders.extend(made)

    def place(self, option, path):
        """
        Create the temporary file of the output ``path`` now; return its path, to write by name.

        For a writer that takes a file name (matplotlib): the temporary name keeps the
        extension, so a format read from it is the output's.

        :raises OutputError: when the temporary file cannot be made.
        """
        pending = _Pending(option, path, None, None)
        self.pending.append(pending)
        self.opened += 1
        return pending.temporary

    def commit(self):
        """
        Put every output in place: sync each, then rename them all.

        SIGINT and SIGTERM are held off during the renames (delivered after them), so a signal
        cannot leave some outputs renamed and others not.

        :raises OutputError: when one cannot be synced or renamed (then none is renamed, or
            the ones renamed before it stay, each whole).
        """
        for pending in self.pending:
            pending.finish()
        held = {signal.SIGINT, signal.SIGTERM}
        try:
            previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
        except (AttributeError, ValueError, OSError):
            previous = None
        try:
            folders = set()
            for pending in self.pending:
                try:
                    os.replace(pending.temporary, pending.destination)
                except OSError as error:
                    raise OutputError(pending.option, pending.path, error) from None
                folders.add(os.path.dirname(pending.destination))
            self.committed = True
            for folder in folders:
                _sync_folder(folder)
        finally:
            if previous is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)

    def on_discard(self, cleanup):
        """Call ``cleanup()`` (quietly) in :meth:`discard`, before the files are removed."""
        self.cleanups.append(cleanup)

    def discard(self):
        """Remove every temporary file not yet renamed, and the folders made empty (quietly)."""
        for cleanup in self.cleanups:
            with contextlib.suppress(Exception):
                cleanup()
        self.cleanups = []
        for pending in self.pending:
            pending.remove()
        self.pending = []
        for folder in self.folders:  # deepest first
            with contextlib.suppress(OSError):
                os.rmdir(folder)
        self.folders = []


def _sync_folder(folder):
    """Sync a folder, so that its renames survive a crash (quietly where it cannot be)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class Sink:
    """
    A text output of an :class:`OutputSet` whose write errors name its option and path.

    ``csv.writer(sink)`` writes through it too.
    """

    def __init__(self, files, option, path, newline=None):
        """
        Create the temporary file of ``path`` in ``files``.

        :raises OutputError: when it cannot be made.
        """
        self.option = option
        self.path = os.fspath(path)
        self.stream = files.stream(option, path, 'w', newline)

    def write(self, text):
        """Write ``text``; an ``OSError`` (a full disk) is this output's :class:`OutputError`."""
        try:
            return self.stream.write(text)
        except OSError as error:
            raise OutputError(self.option, self.path, error) from None


def run_command(prog, body, argv):
    """
    Run ``body(argv, files)`` with a fresh :class:`OutputSet` and return its exit status.

    SIGINT and SIGTERM stop it with one line and exit 130 or 143 (:func:`..cli.stopped`);
    whatever ends it, what ``body`` did not commit is removed.
    """
    files = OutputSet()
    with cli.interruptible():
        try:
            with files:
                return body(argv, files)
        except cli.Interrupted as stop:
            return cli.stopped(prog, stop, files)


def refuse_clashes(parser, inputs, outputs):
    """:func:`check_paths`, a clash refused by ``parser`` (one line, exit 2)."""
    try:
        check_paths(inputs, outputs)
    except PathClashError as error:
        parser.error(str(error))
