"""Atomic file writes: write under a temporary name in the target's directory, then rename.

An interrupted write never leaves a partial file under the final name, and a reader never
sees one half-written (``os.replace`` is atomic on POSIX within one file system). Writes are
durable: the temporary file is flushed and fsync'ed before the rename and its directory
after it, so a power cut leaves either the old file or the whole new one.

A temporary file is ``flock``-ed by its writer from its creation to its rename, whatever
the entry point (a sweep job, ``simulate``, :func:`flexrun.run_to_store`, a manifest or
the index): :func:`claim_temporary` (``runs gc``, the sweep's clean-up) deletes only a
temporary that no live writer holds. A writer killed with ``kill -9`` loses its lock with
its process, so what it left is claimed; a writer alive keeps its file.

Many files at once (a sweep worker's group of points): :func:`stage_bytes` writes each
under its held temporary, :func:`sync_staged` makes them all durable with one flush of the
file system where it can (``syncfs``; each flush of this machine's disk costs about 4 ms
however little it writes), then :meth:`Staged.commit` renames each into place and
:func:`fsync_path` of the directory makes the renames durable: the same guarantee as
:func:`write_bytes` (a power cut leaves no file, the old one or the whole new one) at one
or two disk flushes for the group instead of two per file.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_text", "write_bytes", "fsync_path", "claim_temporary",
           "Staged", "stage_bytes", "sync_staged"]


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it to ``path``.

    On any exception (KeyboardInterrupt included) the temporary file is removed and the
    exception propagates; ``path`` is left as it was. The file gets the usual permissions
    (``0666`` less the umask), not ``mkstemp``'s ``0600``.

    Parameters
    ----------
    path : str or Path
        Final file name; its directory is created if needed.
    suffix : str
        Suffix of the temporary name (it starts with a dot, so store scans skip it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _held_temporary(path, suffix)
    try:
        yield Path(tmp)
        fsync_path(tmp)
        os.replace(tmp, path)
        fsync_path(path.parent)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    finally:
        os.close(fd)  # the lock goes with the descriptor, after the rename


def _held_temporary(path: Path, suffix: str) -> tuple[int, str]:
    """A new temporary beside ``path``, ``flock``-ed by this process: ``(fd, name)``.

    :func:`claim_temporary` may win the race for a file just created (before its writer
    locked it) and delete it; the writer then finds its file unlinked and makes another.
    """
    for _ in range(100):
        # mkstemp's way (O_EXCL, a random name), with the usual permissions (0666 less the
        # umask) given at creation: no chmod after it
        tmp = os.path.join(path.parent, f".{path.name}.{os.urandom(6).hex()}{suffix}")
        try:
            fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC
                         | getattr(os, "O_NOFOLLOW", 0), 0o666)
        except FileExistsError:
            continue
        fcntl.flock(fd, fcntl.LOCK_EX)
        if os.fstat(fd).st_nlink > 0:
            return fd, tmp
        os.close(fd)
    raise OSError(f"cannot keep a temporary file in {path.parent}")


def claim_temporary(path: str | Path, dry_run: bool = False) -> bool:
    """Delete the temporary file ``path`` if no live writer holds it (see the module
    docstring); with ``dry_run`` only say whether it would be deleted.

    A link or anything but a regular file is left alone (never opened, never followed).

    Returns
    -------
    bool
        The file was (or would be) deleted.
    """
    path = Path(path)
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return False
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False  # a live writer
        try:  # still the file we locked (not renamed into place meanwhile)?
            if os.lstat(path).st_ino != os.fstat(fd).st_ino:
                return False
            if not dry_run:
                os.unlink(path)
        except OSError:
            return False
        return True
    finally:
        os.close(fd)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def fsync_path(path: str | Path) -> None:
    """fsync a file or a directory by name (a directory that refuses is left as it is)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        if Path(path).is_dir():
            return  # some file systems do not open directories for reading
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not Path(path).is_dir():
            raise
    finally:
        os.close(fd)


def write_bytes(path: str | Path, data: bytes | memoryview, suffix: str = ".tmp") -> Path:
    """Write ``data`` to ``path`` atomically and durably with ordinary file I/O.

    Every error (``ENOSPC``, ``EROFS``, ``EACCES``) is an :class:`OSError` raised here,
    with nothing left behind: neither the temporary file nor a partial ``path``.
    """
    path = Path(path)
    with atomic_path(path, suffix) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
    return path


class Staged:
    """A file written under its held temporary, not yet in place (:func:`stage_bytes`).

    Attributes
    ----------
    path : Path
        Where it goes.
    tmp : Path
        The temporary (beside ``path``; locked by this process until committed or dropped).
    """

    def __init__(self, path: Path, tmp: Path, fd: int):
        self.path, self.tmp, self._fd = path, tmp, fd

    def commit(self) -> Path:
        """Rename the temporary into place (after :func:`sync_staged`); the caller makes
        the directory durable (:func:`fsync_path`) once for all its files."""
        try:
            os.replace(self.tmp, self.path)
        except BaseException:
            self.drop()
            raise
        self._close()
        return self.path

    def drop(self) -> None:
        """Remove the temporary (the file is not wanted after all)."""
        try:
            os.unlink(self.tmp)
        except OSError:
            pass
        self._close()

    def _close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def stage_bytes(path: str | Path, data: bytes | memoryview, suffix: str = ".tmp") -> Staged:
    """Write ``data`` under a held temporary beside ``path`` (not synced, not in place).

    Raises
    ------
    OSError
        Nothing is left behind then.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _held_temporary(path, suffix)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        os.close(fd)
        raise
    return Staged(path, Path(tmp), fd)


def _syncfs(fd: int) -> bool:
    """``syncfs(fd)`` (Linux): the file system of ``fd`` flushed in one go; False where
    there is no such call or it failed."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.syncfs(fd) == 0
    except (OSError, AttributeError):
        return False


def sync_staged(staged: list[Staged]) -> None:
    """Make the temporaries of ``staged`` durable: one ``syncfs`` for more than two files
    on one file system (where there is one), else ``fsync`` of each."""
    if len(staged) > 2 and _syncfs(staged[0]._fd):
        return
    for s in staged:
        os.fsync(s._fd)
