"""Files that a crash cannot leave half-written, output folders that links cannot steer, one writer per folder.

Every file pibb-tl writes goes through :func:`atomic_write` (or, for a writer
that needs a file name, ffmpeg's, :func:`atomic_path`): a temporary file in
the same folder, flushed and ``fsync``-ed, then moved into place with
``os.replace``. A kill at any moment leaves either the old file or the new
one, never a truncated one; it can leave a temporary ``.NAME.*.tmp`` behind,
which :func:`remove_stale_temporaries` deletes on the next run. Links are
refused rather than followed (:func:`refuse_link`), so a link planted in an
output folder cannot redirect a write or feed a read. A write that fails
(a full disk) raises an ``OSError`` naming the file.

One process writes into an output folder at a time: :func:`folder_lock` holds
an exclusive ``flock`` on the folder's :data:`LOCK_NAME` for the life of a
command. The kernel releases it when the process ends, however it ends
(``kill -9`` included), so a lock is never stale; a second writer is refused
at once (:class:`FolderBusyError`: one line, exit code 2 in the CLI). Only
the holder deletes stale temporaries, so a clean-up never removes a live
writer's temporary.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO

from pibb_tl.errors import PibbTlError

__all__ = [
    "FolderBusyError", "LOCK_NAME", "OutputPathError", "atomic_path", "atomic_write", "folder_lock", "refuse_link",
    "remove_stale_temporaries", "temporary_pattern",
]

# The permissions a plain open() would give a new file (mkstemp's are 0600).
_UMASK = os.umask(0o022)
os.umask(_UMASK)

#: The lock file of an output folder (:func:`folder_lock`); it stays in the folder, empty of meaning once unlocked.
LOCK_NAME = ".pibb-tl.lock"


class OutputPathError(PibbTlError):
    """An output path that pibb-tl will not write to (a link, a file where a folder belongs...)."""


class FolderBusyError(OutputPathError):
    """Another live process holds the output folder's lock (:func:`folder_lock`)."""


def temporary_pattern(name: str) -> str:
    """The glob of the temporary files :func:`atomic_write` and :func:`atomic_path` use for a file ``name``."""
    return f".{name}.*.tmp*"


def refuse_link(path: str | os.PathLike[str]) -> Path:
    """``path``, or an :class:`OutputPathError` if it is a symbolic link."""
    p = Path(path)
    if p.is_symlink():
        raise OutputPathError(
            f"{p} is a symbolic link; pibb-tl neither writes nor reads through links in its output "
            "folders: remove the link or choose another --out")
    return p


def _named(exc: OSError, path: Path) -> OSError:
    """``exc`` with ``path`` as its file name when it has none (``ENOSPC`` from a write has none)."""
    if exc.filename is None:
        return type(exc)(exc.errno, exc.strerror or str(exc), str(path))
    return exc


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, suffix: str = "") -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces it when the block ends without an error.

    For writers that take a file name instead of a file object (ffmpeg). The
    temporary is ``.NAME.XXXXXXXX.tmp`` followed by ``suffix``; it is
    ``fsync``-ed before the replacement, deleted on an error. A link at
    ``path`` is refused.

    Yields
    ------
    pathlib.Path
        The temporary file (it exists, empty).
    """
    target = refuse_link(path)
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp" + suffix, dir=target.parent)
    except OSError as exc:
        raise _named(exc, target) from None
    tmp = Path(name)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        os.close(fd)
        yield tmp
        fd = os.open(tmp, os.O_RDONLY | os.O_NOFOLLOW)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        refuse_link(target)
        os.replace(tmp, target)
    except OSError as exc:
        _unlink(tmp)
        raise _named(exc, target) from None
    except BaseException:
        _unlink(tmp)
        raise


def _unlink(path: str | os.PathLike[str]) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], None]) -> Path:
    """Write ``path`` atomically: ``write(fh)`` fills a temporary file that then replaces ``path``.

    Parameters
    ----------
    path : path
        The file to (re)write. Its folder must exist; a link at ``path`` is
        refused.
    write : callable
        Called with a binary file object open for writing.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    OSError
        The write failed (a full disk, say); its ``filename`` is ``path``.
        ``path`` is left as it was.
    """
    target = Path(path)
    with atomic_path(target) as tmp:
        try:
            with open(tmp, "wb") as fh:
                write(fh)
        except OSError as exc:
            raise _named(exc, target) from None
    return target


def remove_stale_temporaries(folder: str | os.PathLike[str], names: Iterable[str]) -> list[Path]:
    """Delete the temporaries that a killed :func:`atomic_write` left for files ``names`` in ``folder``.

    ``names`` may be globs (``"restart-*.npz"``). Only regular files are
    removed. Returns the paths deleted. Call it only while holding the
    folder's :func:`folder_lock`: a temporary of another live writer is not
    stale.
    """
    base = Path(folder)
    removed = []
    for name in names:
        for tmp in base.glob(temporary_pattern(name)):
            if tmp.is_file() and not tmp.is_symlink():
                try:
                    tmp.unlink()
                except FileNotFoundError:
                    continue
                removed.append(tmp)
    return removed


# The locks this process holds: folder (device, inode) -> [descriptor, depth].
_held: dict[tuple[int, int], list[int]] = {}
_held_guard = threading.Lock()


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike[str], *, option: str = "--out",
                discard_on_error: bool = False) -> Iterator[Path]:
    """Hold the exclusive writer's lock of ``folder`` (created if missing) for the block.

    An ``flock`` on ``folder/.pibb-tl.lock``, taken without waiting: a
    folder locked by another live process is refused at once. The kernel
    drops the lock when the process ends, ``kill -9`` included, so there is no
    stale lock to clean up. The lock file records the holder's process id (for
    the message). Re-entrant within one process (a nested block of the same
    folder returns at once); the descriptor is not inherited by programs the
    process starts.

    Parameters
    ----------
    folder : path
        The output folder.
    option : str
        How messages name the folder (``"--out"``).
    discard_on_error : bool
        The folder was made for this block (an export that may be refused):
        when the block raises, the lock file is deleted while still held, and
        the folder too if nothing else is in it, so that a refusal leaves
        nothing behind.

    Raises
    ------
    FolderBusyError
        Another process holds the lock: one line naming the folder and that
        process.
    OutputPathError
        The lock file is a link, or cannot be created.
    """
    out = refuse_link(folder)
    try:
        out.mkdir(parents=True, exist_ok=True)
        st = out.stat()
    except OSError as exc:
        raise OutputPathError(f"{option} {out}: cannot create the folder ({exc.strerror or exc})") from None
    key = (st.st_dev, st.st_ino)
    with _held_guard:
        entry = _held.get(key)
        if entry is not None:
            entry[1] += 1
    if entry is None:
        entry = [_acquire(out, option), 1]
        with _held_guard:
            _held[key] = entry
    try:
        yield out
    except BaseException:
        if discard_on_error and entry[1] == 1:
            with contextlib.suppress(OSError):
                os.unlink(out / LOCK_NAME)  # still held: a new locker finds a new file (see _acquire)
                out.rmdir()
        raise
    finally:
        with _held_guard:
            entry[1] -= 1
            last = entry[1] == 0
            if last:
                del _held[key]
        if last:
            os.close(entry[0])  # closing the last descriptor releases the flock


def _acquire(out: Path, option: str) -> int:
    path = refuse_link(out / LOCK_NAME)
    while True:
        fd = _lock_file(out, path, option)
        try:
            current = os.stat(path, follow_symlinks=False)
        except FileNotFoundError:
            current = None
        mine = os.fstat(fd)
        if current is not None and (current.st_dev, current.st_ino) == (mine.st_dev, mine.st_ino):
            break
        # The holder deleted the file between our open and our lock (discard_on_error): lock the new one.
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except OSError:
        pass  # the pid is for messages only
    return fd


def _lock_file(out: Path, path: Path, option: str) -> int:
    """A descriptor of ``path`` holding its exclusive ``flock``, or the one-line refusal."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666 & ~_UMASK)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            refuse_link(path)
        raise OutputPathError(f"{option} {out}: cannot create its lock file {LOCK_NAME} "
                              f"({exc.strerror or exc})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        try:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        except OSError:
            holder = ""
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            who = f"process {holder}" if holder.isdigit() else "another process"
            raise FolderBusyError(
                f"{option} {out}: {who} is writing into this folder (one pibb-tl writer per output folder); "
                "wait for it to end or choose another folder") from None
        raise OutputPathError(f"{option} {out}: cannot lock {LOCK_NAME} ({exc.strerror or exc})") from None
    return fd
