"""pi2jax: PI² learning of trajectories and variable impedance (gain schedules) in JAX + MJX.

Reproduces Buchli, Stulp, Theodorou, Schaal, "Learning Variable Impedance Control", IJRR 2011.
Importing it changes no setting; call :func:`configure_cpu` first in a script that wants the CLI's
CPU settings, and :func:`enable_compilation_cache` for JAX's persistent cache.
"""

from pi2jax.base.runtime import compiler_options, configure_cpu, enable_compilation_cache

__all__ = ["compiler_options", "configure_cpu", "enable_compilation_cache"]
__version__ = "0.1.0"
