"""The physics engines a task's roll-outs run in: one file each over
:class:`pi2jax.engines.base.Engine`, and one registry line each here.

    from pi2jax import engines
    task = engines.use_engine(task, "mujoco")       # or an Engine instance, or "module:Class"
    engines.register(MyEngine)                      # an engine of your own, by its ``name``

Importing this module imports nothing heavy: a command line can check a name at once.
"""

from __future__ import annotations

from pi2jax.base.registry import Registry

ENGINES = Registry("engine", {
    "mjx": "pi2jax.engines.mjx:MJX",             # MuJoCo MJX (default): JAX, shards, grad
    "mujoco": "pi2jax.engines.mujoco:MuJoCo",    # MuJoCo's C engine, through a host callback
})
register = ENGINES.register


def use_engine(task, engine):
    """The task with its roll-outs run by ``engine``: a name ("mjx", the default, differentiable;
    "mujoco", MuJoCo's C engine on all CPU cores), ``module.path:Class``, an Engine subclass
    (built with its ``for_task``) or an instance (used as it is, without ``for_task``'s checks).
    ValueError (one line) if the task cannot use it."""
    from pi2jax.engines.base import Engine

    if not isinstance(engine, Engine):
        cls = engine if isinstance(engine, type) else ENGINES.get(engine)
        if not (isinstance(cls, type) and issubclass(cls, Engine)):
            raise ValueError(f"{engine!r} is not a pi2jax.engines.base.Engine subclass")
        engine = cls.for_task(task)
    if task.hyper.randomize != ():  # a randomised task (model_errors.Ranges): can this engine run it?
        engine.check_randomized(task)
    return task.replace(spec=task.spec.replace(engine=engine))
