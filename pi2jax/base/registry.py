"""A name -> class registry of variants (methods, engines), importing nothing until asked.

The built-in entries are ``"module.path:Class"`` strings, so that a command line can list and
check the names without starting JAX; :meth:`Registry.register` adds a class of your own, and a
``module.path:Class`` name not registered is imported when resolved.
"""

from __future__ import annotations

import importlib


class Registry:
    """kind: what the entries are, for messages ("method", "engine"); entries: {name: class or
    "module.path:Class"}."""

    def __init__(self, kind: str, entries: dict):
        self.kind, self._entries = kind, dict(entries)

    def names(self) -> tuple[str, ...]:
        """The registered names, built-in first, in the order they were registered."""
        return tuple(self._entries)

    def register(self, cls, name: str | None = None):
        """Register ``cls`` under ``name`` (default: its ``name`` attribute); returns ``cls``, so
        that it can decorate the class. ValueError for a name taken by another class."""
        name = getattr(cls, "name", "") if name is None else name
        if not isinstance(name, str) or not name or ":" in name:
            raise ValueError(f"a {self.kind} needs a name without ':', got {name!r}")
        if name in self._entries and self._entries[name] is not cls:
            raise ValueError(f"a {self.kind} named {name!r} is registered already")
        self._entries[name] = cls
        return cls

    def unregister(self, name: str) -> None:
        """Remove a name :meth:`register` added (a built-in entry stays)."""
        entry = self._entries.get(name)
        if entry is not None and not isinstance(entry, str):
            del self._entries[name]

    def name_of(self, cls) -> str:
        """The name ``cls`` is registered under, or its ``module.path:Class`` (imports nothing)."""
        reference = f"{cls.__module__}:{cls.__qualname__}"
        for name, entry in self._entries.items():
            if entry is cls or entry == reference:
                return name
        return reference

    def knows(self, name) -> bool:
        """Whether ``name`` is registered, or names a ``module.path:Class`` (imports nothing)."""
        return isinstance(name, str) and (name in self._entries or _is_reference(name))

    def choices(self) -> str:
        return f"{', '.join(self.names())}, or module.path:Class"

    def check_name(self, name: str) -> str:
        """``name`` if :meth:`knows` it; ValueError (one line) otherwise. Imports nothing."""
        if not self.knows(name):
            raise ValueError(f"unknown {self.kind} {name!r}; choose one of {self.choices()}")
        return name

    def get(self, name: str):
        """The class registered as ``name``, or imported from ``module.path:Class``; ValueError
        (one line) when there is none."""
        self.check_name(name)
        entry = self._entries.get(name, name)
        if isinstance(entry, str):
            module, _, attr = entry.partition(":")
            try:
                entry = getattr(importlib.import_module(module), attr)
            except Exception as err:  # not found, or the module's own error on import: one line
                first = str(err).splitlines()[0] if str(err) else ""
                raise ValueError(f"cannot import the {self.kind} {entry!r}: {type(err).__name__}: {first}") from None
        return entry


def _is_reference(name: str) -> bool:
    module, sep, attr = name.partition(":")
    return bool(sep and module and attr.isidentifier())
