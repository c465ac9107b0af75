"""The update methods of the PI² family: one file each over :class:`pi2jax.methods.base.Method`,
and one registry line each here.

    from pi2jax import methods
    task = methods.with_method(task, "pi2-cma")      # or a Method instance, or "module:Class"
    methods.register(MyMethod)                      # a method of your own, by its ``name``

Importing this module imports nothing heavy: a command line can check a name at once.
"""

from __future__ import annotations

from pi2jax.base.registry import Registry

METHODS = Registry("method", {
    "pi2": "pi2jax.methods.pi2:PI2",             # Table 1
    "pibb": "pi2jax.methods.pibb:PIBB",          # PI^BB
    "pi2-cma": "pi2jax.methods.pi2_cma:PI2CMA",  # PI²-CMA
    "pi2-csa": "pi2jax.methods.pi2_csa:PI2CSA",  # PI² with a cumulative step-size path
})
register = METHODS.register


def resolve(method):
    """A :class:`pi2jax.methods.base.Method` instance from a name, a ``module.path:Class``, a
    Method subclass or an instance; ValueError (one line) otherwise."""
    from pi2jax.methods.base import Method

    cls = type(method) if isinstance(method, Method) else method
    if not isinstance(cls, type):
        cls = METHODS.get(method)
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise ValueError(f"{method!r} is not a pi2jax.methods.base.Method subclass")
    if cls.weigh is Method.weigh:
        raise ValueError(f"method {method!r} does not define weigh, the update from its roll-outs")
    return method if isinstance(method, Method) else cls()


def own_params(task, method):
    """The tunable numbers of ``method`` (a Method) for ``task``: the task's ``hyper.method`` when
    the task runs that method already, else the method's defaults in the task's dtype."""
    import jax
    import jax.numpy as jnp

    if type(method) is type(task.spec.method):
        return task.hyper.method  # the same method: keep the numbers set on the task
    dtype = task.theta0["traj"].dtype
    return jax.tree.map(lambda x: jnp.asarray(x, dtype), method.default_params())


def with_method(task, method):
    """The task with its update ``method`` (a name, ``module.path:Class``, class or instance):
    a static field of the spec (another compiled iteration), and the method's own tunable
    numbers as ``task.hyper.method``. ValueError (one line) for an unknown method, or one that
    cannot run with the task's settings (e.g. "pibb" with noise per time step)."""
    method = resolve(method)
    method.check(task.spec.noise_per_step)
    return task.replace(spec=task.spec.replace(method=method),
                        hyper=task.hyper._replace(method=own_params(task, method)))
