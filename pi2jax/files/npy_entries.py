"""The .npy entries of an .npz archive, checked from their headers before any data is read: the
one check that :mod:`pi2jax.files.policy` and :mod:`pi2jax.files.checkpoint` make of a file they trust nothing in."""

from __future__ import annotations

import math
import zipfile
from typing import NamedTuple

import numpy as np

_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0,
                   (2, 0): np.lib.format.read_array_header_2_0}


class EntryError(ValueError):
    """An entry whose header is unreadable, declares Python objects, or disagrees with its size;
    the message says how, as a phrase that follows the entry's name ("kp is damaged: ...")."""


class Entry(NamedTuple):
    """An entry's zip record and what its .npy header says."""

    info: zipfile.ZipInfo
    shape: tuple
    dtype: np.dtype
    nbytes: int  # of data, as the header describes it


def read_header(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> Entry:
    """The header of entry ``info`` of the open archive ``zf``: a .npy of version 1.0 or 2.0, of
    numbers or text (no Python objects or records), whose stored size is exactly its header's
    plus the data the header describes. Raises EntryError; the zip's own errors pass through."""
    with zf.open(info) as f:
        version = np.lib.format.read_magic(f)
        read = _HEADER_READERS.get(version)
        if read is None:
            raise EntryError(f"is a .npy of version {version}, not 1.0 or 2.0")
        shape, _, dtype = read(f, max_header_size=10_000)
        header = f.tell()
    if dtype.hasobject or dtype.fields is not None:
        raise EntryError("holds Python objects or records, not numbers or text")
    nbytes = math.prod(shape) * dtype.itemsize
    if info.file_size != header + nbytes:
        raise EntryError(f"is damaged: its header describes {nbytes} bytes of data, its zip entry "
                         f"holds {info.file_size - header}")
    return Entry(info, tuple(shape), dtype, nbytes)
