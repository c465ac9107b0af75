"""Whether a directory can be written: a run's directory, the compilation cache."""

from __future__ import annotations

import os
import tempfile


def check_writable(directory) -> None:
    """Raise OSError (naming ``directory``) unless a file can be created in it."""
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".write-check.", suffix=".tmp")
    except OSError as err:
        raise OSError(err.errno, err.strerror or str(err), str(directory)) from None
    os.close(fd)
    os.unlink(tmp)
