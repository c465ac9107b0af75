"""A run's directory (``python -m pi2jax.train``): owned by one process at a time, its files
replaced whole.

- :class:`Lock`: an exclusive ``fcntl.flock`` on ``DIR/.lock``, taken before a run writes anything
  and held until it ends. The operating system releases it when the process dies, SIGKILL
  included, so a stale lock never needs removing; a second process is refused at once
  (:class:`Busy`).
- :func:`atomic_path`, :func:`atomic_file`, :func:`write_text`: a file written under a unique
  temporary name in its own directory, flushed to disk (fsync) and renamed over the old one
  (``os.replace``), so that a reader, or a process killed at any moment, finds the old complete
  file or the new complete one, and two processes never share a temporary file.
- :func:`move_aside`: a whole directory renamed to ``DIR.old-<date>-<time>`` in one step.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import tempfile
import time
from pathlib import Path

from pi2jax.base.writable import check_writable  # noqa: F401  a run directory's check
from pi2jax.base.safe_paths import open_for_writing

LOCK = ".lock"
READ_ONLY = (errno.EACCES, errno.EPERM, errno.EROFS)
# the temporary names of atomic_path: ".<name>.<8 random characters>.tmp[<suffix>]"
_TEMP = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp(\.[A-Za-z0-9]+)?$")


class Busy(ValueError):
    """The directory belongs to another running process (its message is one line)."""


def _same_file(fd: int, path: Path) -> bool:
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    own = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)


class Lock:
    """The exclusive lock of ``directory`` (``directory/.lock``); a context manager.

    :meth:`acquire` raises :class:`Busy` when another process holds it, ValueError (one line) when
    a symbolic link or a special file stands in the lock file's place (it is never written
    through), and OSError when the directory cannot be created or the lock file cannot be opened
    (a read-only directory). The lock
    file holds the owner's process id, for the message of a refused process; it is never removed.
    """

    def __init__(self, directory, create: bool = False):
        self.directory, self.create, self._fd = Path(directory), create, None
        self._made = False  # whether acquire() made the directory
        self._found: set[str] = set()  # the names in the directory when the lock was taken

    @property
    def path(self) -> Path:
        return self.directory / LOCK

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> Lock:
        for _ in range(10):
            if self.create and not self.directory.exists():
                self.directory.mkdir(parents=True, exist_ok=True)
                self._made = True
            try:
                fd = open_for_writing(self.path, os.O_RDWR | os.O_CREAT)  # no link, no device
            except FileNotFoundError:
                if self.create:  # the directory was moved away just now: make it again
                    continue
                raise
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _holder(fd)
                os.close(fd)
                raise Busy(f"{self.directory} is in use by another run{holder}; wait for it to end "
                           "or use another directory") from None
            if _same_file(fd, self.path):
                self._fd = fd
                self._found = {p.name for p in self.directory.iterdir()} - {LOCK}
                with contextlib.suppress(OSError):  # the process id is only for messages
                    os.ftruncate(fd, 0)
                    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                return self
            os.close(fd)  # the directory was moved aside between open and flock: lock the new one
        raise Busy(f"{self.directory} keeps changing under another process; try again")

    def release(self, tidy: bool = False) -> None:
        """Release the lock. tidy: a run that wrote nothing leaves nothing: when the directory holds
        only the lock file and what it held when the lock was taken, the file goes, and the
        directory too if :meth:`acquire` made it."""
        if self._fd is None:
            return
        names = {p.name for p in self.directory.iterdir()} if tidy else set()
        alone = tidy and LOCK in names and names - {LOCK} <= self._found
        if alone:
            with contextlib.suppress(OSError):
                self.path.unlink()  # still held: a process that opened it now is refused
        os.close(self._fd)  # closing the file releases the flock
        self._fd = None
        if alone and self._made:
            with contextlib.suppress(OSError):
                self.directory.rmdir()

    def __enter__(self) -> Lock:
        return self if self.held else self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 32, 0).decode().strip()
    except (OSError, UnicodeDecodeError):
        return ""
    return f" (process {text})" if text.isdigit() else ""


_umask = []


def _file_mode() -> int:
    """The mode ``open`` gives a new file (0o666 less the umask); mkstemp's own is 0o600."""
    if not _umask:
        mask = os.umask(0o022)  # reading the umask means setting it: put it straight back
        os.umask(mask)
        _umask.append(mask)
    return 0o666 & ~_umask[0]


def _with_name(err: OSError, path) -> OSError:
    """``err`` naming ``path`` (the file meant, not its temporary name)."""
    return OSError(err.errno, err.strerror or str(err), str(path))


def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):  # not every file system lets a directory be fsynced
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(path, keep_suffix: bool = False):
    """Yield a new temporary path beside ``path`` (its name ends with ``path``'s suffix when
    ``keep_suffix``, for writers that add one, e.g. ``np.savez``) for the caller to write; then
    fsync it and rename it over ``path``. On any exception, or a signal's, the temporary file is
    removed and ``path`` is left as it was. An OSError names ``path``."""
    path = Path(path)
    suffix = ".tmp" + (path.suffix if keep_suffix else "")
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    except OSError as err:
        raise _with_name(err, path) from None
    try:
        try:
            os.fchmod(fd, _file_mode())
        finally:
            os.close(fd)
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise _with_name(err, path) from None
        raise
    _fsync_dir(path.parent)


@contextlib.contextmanager
def atomic_file(path, mode: str = "wb"):
    """:func:`atomic_path` as an open file (``mode`` "wb" or "w")."""
    with atomic_path(path) as tmp, open(tmp, mode) as f:
        yield f
        f.flush()


def write_text(path, text: str) -> None:
    """Replace ``path`` by ``text`` atomically."""
    with atomic_file(path, "w") as f:
        f.write(text)


def remove_temporaries(directory) -> list[Path]:
    """Delete the temporary files that :func:`atomic_path` left in ``directory`` when a process was
    killed (call it holding the directory's :class:`Lock`). Returns what was removed."""
    removed = []
    with contextlib.suppress(OSError):
        for p in Path(directory).iterdir():
            if _TEMP.match(p.name) and p.is_file():
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
    return removed


def move_aside(directory) -> Path:
    """Rename ``directory`` to a new sibling ``<name>.old-<YYYYmmdd-HHMMSS>[-N]``, in one step.
    Returns the new path; OSError when it cannot be renamed."""
    directory = Path(os.path.abspath(directory))  # "." has no name to put beside it
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for n in range(1, 1000):
        target = directory.with_name(f"{directory.name}.old-{stamp}" + (f"-{n}" if n > 1 else ""))
        if not os.path.lexists(target):
            os.rename(directory, target)
            return target
    raise OSError(errno.EEXIST, "too many moved-aside runs", str(directory))
