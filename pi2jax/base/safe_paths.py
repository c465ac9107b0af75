"""Files opened so that what stands in their place cannot hurt a run.

- :func:`open_for_writing`: a file a run writes in place (its lock, its history) is opened without
  following a symbolic link and must be a regular file: a link, a device, a FIFO or a socket in
  its place is refused in one line and never written through, and no link's target is created.
- :func:`check_readable`: a file a command reads (a policy, a checkpoint, a history, a summary, a
  model) must be a regular file of bounded size, checked before it is opened, so that a device
  (``/dev/zero``), a FIFO or a directory gets one line at once instead of a hang or a read without
  end. A symbolic link to a regular file is read as that file.
"""

from __future__ import annotations

import errno
import os
import stat

MiB = 1 << 20
GiB = 1 << 30


def kind(mode: int) -> str:
    """What a file of ``st_mode`` is, in words."""
    for test, name in ((stat.S_ISDIR, "directory"), (stat.S_ISFIFO, "FIFO"), (stat.S_ISSOCK, "socket"),
                       (stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"),
                       (stat.S_ISLNK, "symbolic link")):
        if test(mode):
            return name
    return "regular file" if stat.S_ISREG(mode) else "special file"


def open_for_writing(path, flags: int, mode: int = 0o644) -> int:
    """``os.open(path, flags)`` for a file written in place: never through a symbolic link, and
    only a regular file (one that does not exist is created). Returns the descriptor; ValueError
    (one line) for anything else in its place; OSError (naming ``path``) for the system's own
    refusals."""
    path = os.fspath(path)
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, mode)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise ValueError(f"{path} is a symbolic link: pi2jax does not write through one; "
                             "remove it") from None
        if err.errno == errno.ENXIO:  # a FIFO with no reader, opened for writing
            raise ValueError(f"{path} is a FIFO, not a regular file: remove it") from None
        raise OSError(err.errno, err.strerror, path) from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise ValueError(f"{path} is a {kind(st.st_mode)}, not a regular file: remove it")
    return fd


def check_readable(path, max_bytes: int, what: str = "") -> int:
    """The size of ``path``, a regular file (or a link to one) of at most ``max_bytes``; ValueError
    (one line, beginning with ``what`` when given) otherwise, or when it does not exist. Nothing is
    opened."""
    label = f"{what} {os.fspath(path)}" if what else os.fspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ValueError(f"cannot read {label}: no such file") from None
    except OSError as err:
        raise ValueError(f"cannot read {label}: {err.strerror or type(err).__name__}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"cannot read {label}: it is a {kind(st.st_mode)}, not a regular file")
    if st.st_size > max_bytes:
        raise ValueError(f"cannot read {label}: {st.st_size / MiB:.0f} MiB, more than the "
                         f"{max_bytes / MiB:.0f} MiB such a file can be")
    return st.st_size
