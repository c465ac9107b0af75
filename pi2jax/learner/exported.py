"""The traced and lowered PI² iteration kept on disk (``jax.export``), so that a second run skips tracing.

JAX's persistent compilation cache stores compiled XLA programs, but every run still traces and lowers
the iteration in Python first (3-6 s for the MJX tasks on a 2-core CPU). Here the lowered function
itself is serialised with ``jax.export`` under a fingerprint of everything that shapes it; a later run
with the same fingerprint deserialises it instead of tracing, and the persistent cache then supplies
the compiled program.

The fingerprint covers: the versions of pi2jax, jax, jaxlib and mujoco-mjx; the source of every module
of the installed pi2jax package; the task's static spec, with each function in it named by module and
qualified name together with the source of its module file; the task's pytree structure (which holds
MJX's static model fields) and the shapes and dtypes of its arrays and of the state and key; the
devices the function runs on. Anything else a cost function reads (a module it imports and calls, a
global changed at run time) is not covered: after such a change, delete the cache directory or pass
``export_dir=None``.

Only an engine that says it ``exports`` is exported (MJX): the ``mujoco`` engine calls back into
Python, which ``jax.export`` cannot serialise.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import inspect
import os
import re
import sys
import tempfile
from importlib.metadata import version
from pathlib import Path

import jax
import numpy as np

import pi2jax

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # pi2jax/: every source file of the package
_source_digest: str | None = None


def _package_source() -> str:
    global _source_digest
    if _source_digest is None:
        h = hashlib.sha256()
        for path in sorted(_PACKAGE_DIR.rglob("*.py")):
            h.update(str(path.relative_to(_PACKAGE_DIR)).encode())
            h.update(path.read_bytes())
        _source_digest = h.hexdigest()
    return _source_digest


def _describe(value) -> str:
    """A stable text for one static field: functions by name and the source of their module file."""
    if callable(value) and hasattr(value, "__qualname__"):
        module = sys.modules.get(getattr(value, "__module__", ""), None)
        try:
            source = Path(inspect.getsourcefile(module)).read_bytes() if module else b""
        except (TypeError, OSError):
            source = b""
        return f"{value.__module__}:{value.__qualname__}:{hashlib.sha256(source).hexdigest()}"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):  # a method, an engine
        return f"{_describe(type(value))}:{value!r}"  # its class's source, which may be a user's
    return repr(value)


def fingerprint(task, example_args: tuple, devices: tuple[str, ...], label: str = "") -> str:
    """SHA-256 (hex) of everything that shapes the lowered iteration of ``task`` (see the module)."""
    h = hashlib.sha256()
    for part in (label, pi2jax.__version__, jax.__version__, version("jaxlib"), version("mujoco-mjx"),
                 _package_source(), *devices):
        h.update(part.encode())
        h.update(b"\0")
    for field in dataclasses.fields(task.spec):
        h.update(f"{field.name}={_describe(getattr(task.spec, field.name))}\0".encode())
    leaves, treedef = jax.tree.flatten((task.replace(spec=None), example_args))
    h.update(re.sub(r" object at 0x[0-9a-f]+", "", str(treedef)).encode())
    for leaf in leaves:
        h.update(f"{leaf.shape}{leaf.dtype}".encode())
    _static_fields(task.model, h)  # MJX keeps some model fields as NumPy arrays in the tree structure
    _static_fields(task.data, h)
    return h.hexdigest()


def _static_fields(obj, h, depth: int = 0) -> None:
    """Feed every NumPy array and plain value of an MJX dataclass tree (not its JAX arrays) to ``h``."""
    if depth > 8:
        return
    if isinstance(obj, np.ndarray):
        h.update(f"{obj.shape}{obj.dtype}".encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif isinstance(obj, jax.Array):
        return
    elif dataclasses.is_dataclass(obj):
        for field in dataclasses.fields(obj):
            h.update(field.name.encode())
            _static_fields(getattr(obj, field.name), h, depth + 1)
    elif isinstance(obj, (tuple, list)):
        for item in obj:
            _static_fields(item, h, depth + 1)
    elif isinstance(getattr(obj, "array", None), np.ndarray):  # MJX's hashable wrapper
        _static_fields(obj.array, h, depth + 1)
    elif isinstance(obj, (int, float, str, bool, type(None))) or hasattr(obj, "value"):  # numbers, enums
        h.update(repr(obj).encode())


_registered: set = set()


def _register_types(*trees) -> None:
    """Let ``jax.export`` serialise the NamedTuples of an exported function's arguments and results:
    the NamedTuple classes in ``trees``, and those of the NamedTuple instances in them (the learner
    state, with its method's state), each once per process."""
    classes = set()

    def walk(x):
        if isinstance(x, type) and issubclass(x, tuple) and hasattr(x, "_fields"):
            classes.add(x)
        elif isinstance(x, tuple):
            if hasattr(x, "_fields"):
                classes.add(type(x))
            for item in x:
                walk(item)
        elif isinstance(x, dict):
            for item in x.values():
                walk(item)

    walk(trees)
    for cls in classes - _registered:
        with contextlib.suppress(ValueError):  # already registered
            name = f"{cls.__module__}.{cls.__qualname__}"
            jax.export.register_namedtuple_serialization(cls, serialized_name=name)
        _registered.add(cls)


def load(directory: os.PathLike, key: str, example=()):
    """The ``jax.export.Exported`` stored under ``key``, or None (missing or unreadable: rebuilt).
    example: the arguments it was exported for, and its results' NamedTuple classes (registered)."""
    _register_types(example)
    path = Path(directory) / f"{key}.exported"
    try:
        return jax.export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # missing, unreadable, or corrupt (the flatbuffer reader fails in many ways)
        return None


def store(directory: os.PathLike, key: str, exported, example=()) -> bool:
    """Write ``exported`` under ``key`` atomically (a unique temporary file, then a rename). Returns
    False, having written nothing, when the directory cannot be written: the cache is an optimisation.
    example: the arguments it was exported for, and its results' NamedTuple classes (registered)."""
    _register_types(example)
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{key}.", suffix=".tmp")
    except OSError:
        return False
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(exported.serialize())
        os.replace(tmp, directory / f"{key}.exported")
        return True
    except Exception:  # a full disk, or a function jax.export cannot serialise: run without the cache
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        return False
