"""The product's tasks by name, and user tasks by ``"module:function"``.

    make_task("phantom_viapoint", n_rollouts=8)           # one of TASKS
    make_task("my_pkg.my_module:make_task")               # any importable function returning a Task

The same strings are what ``python -m pi2jax.train --task`` takes and what a run records, so a user
task gets every CLI feature (history, figures, checkpoints and --resume, replay).
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys

TASKS = {
    "phantom_viapoint": "pi2jax.tasks.phantom_viapoint:make_task",
    "kuka_viapoint": "pi2jax.tasks.kuka_viapoint:make_task",
    "phantom_switch": "pi2jax.tasks.phantom_switch:make_task",
    "cbi_door": "pi2jax.tasks.cbi_door:make_task",
}


def _known() -> str:
    return f"known tasks: {', '.join(sorted(TASKS))}, or module:function for your own"


def factory(name: str):
    """The function that builds task ``name``: a key of ``TASKS`` or ``"module.path:function"``, the
    module importable from ``sys.path`` or the current directory. Raises ValueError with one line when it
    cannot be found."""
    target = TASKS.get(name, name)
    if ":" not in target:
        raise ValueError(f"unknown task {name!r}; {_known()}")
    module_name, _, func_name = target.partition(":")
    if not module_name or not func_name.isidentifier():
        raise ValueError(f"task {name!r} is not of the form module.path:function")
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())  # as ``python -m`` does, also when called from a script elsewhere
    try:
        module = importlib.import_module(module_name)
    except Exception as err:  # ImportError, or the module's own error on import
        raise ValueError(f"task {name!r}: cannot import {module_name} ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})") from None
    func = getattr(module, func_name, None)
    if not callable(func):
        raise ValueError(f"task {name!r}: module {module_name} has no function {func_name}")
    return func


def accepts(name: str, option: str) -> bool:
    """Whether task ``name``'s function takes the keyword ``option`` (e.g. "n_elite")."""
    params = inspect.signature(factory(name)).parameters
    return option in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def make_task(name: str, **overrides):
    """Build task ``name`` (see :func:`factory`) with keyword overrides (e.g. ``n_rollouts=8``).
    Raises ValueError with one line for an unknown task, a bad override, or a function that does not
    return a :class:`pi2jax.learner.task.Task`."""
    from pi2jax.learner.task import Task

    func = factory(name)
    unknown = [k for k in overrides if not accepts(name, k)]
    if unknown:
        raise ValueError(f"task {name!r} does not take {', '.join(unknown)}")
    task = func(**overrides)
    if not isinstance(task, Task):
        raise ValueError(f"task {name!r}: {func.__name__}() returned {type(task).__name__}, not a pi2jax Task")
    return task
