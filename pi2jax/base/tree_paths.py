"""A pytree leaf's path as plain text: the names that checkpoints and the optimizer's groups use."""

from __future__ import annotations


def path_parts(path) -> tuple[str, ...]:
    """The parts of a ``jax.tree_util`` key path as text: dict keys, attribute names, indices."""
    return tuple(str(getattr(k, "key", getattr(k, "name", getattr(k, "idx", k)))) for k in path)
