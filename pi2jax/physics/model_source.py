"""An MJCF model given as a file path or as the XML text itself: load it, hash it, name it.

A task records its model as ``TaskSpec.model_file``: a path for the product's robots, or the XML text
for a model a user writes inline (``examples/``). Everything that reloads the model (MuJoCo's C
engine, replay, the exported policy's SHA-256) goes through here.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import mujoco

from pi2jax.base import safe_paths

MAX_MJCF_BYTES = 64 * safe_paths.MiB  # an MJCF file (its meshes and includes are MuJoCo's to read)


def is_xml_text(source) -> bool:
    """True when ``source`` is MJCF text rather than a file path."""
    return isinstance(source, str) and source.lstrip().startswith("<")


def describe(source) -> str:
    """A short name for messages: the path, or "MJCF text" for inline XML."""
    return "MJCF text" if is_xml_text(source) else str(source)


def _first_line(err: Exception) -> str:
    """MuJoCo's message on one line (its XML errors span several), at most 200 characters."""
    text = " ".join(str(err).split())
    return (text[:197] + "...") if len(text) > 200 else text or type(err).__name__


def _check_file(source) -> None:
    """An MJCF path must be a regular file of bounded size: a FIFO or device is one line, never
    read."""
    if not is_xml_text(source) and os.path.lexists(source):  # a missing one: MuJoCo's message
        safe_paths.check_readable(source, MAX_MJCF_BYTES, "MJCF")


def open_model(source) -> mujoco.MjModel:
    """Compile the model; ValueError with one line when it does not load."""
    _check_file(source)
    try:
        if is_xml_text(source):
            return mujoco.MjModel.from_xml_string(source)
        return mujoco.MjModel.from_xml_path(str(source))
    except Exception as err:  # mujoco raises ValueError with a multi-line message
        raise ValueError(f"cannot load {describe(source)}: {_first_line(err)}") from None


def open_spec(source) -> mujoco.MjSpec:
    """The editable ``MjSpec`` of the model (for the mujoco engine's PD actuators)."""
    _check_file(source)
    try:
        return mujoco.MjSpec.from_string(source) if is_xml_text(source) else mujoco.MjSpec.from_file(str(source))
    except Exception as err:
        raise ValueError(f"cannot load {describe(source)}: {_first_line(err)}") from None


def sha256(source) -> str:
    """SHA-256 of the file's bytes or of the XML text (UTF-8); "" for no model."""
    if not source:
        return ""
    _check_file(source)
    data = source.encode() if is_xml_text(source) else Path(source).read_bytes()
    return hashlib.sha256(data).hexdigest()
