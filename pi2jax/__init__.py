"""pi2jax: PI² learning of trajectories and variable impedance (gain schedules) in JAX + MJX.

Reproduces Buchli, Stulp, Theodorou, Schaal, "Learning Variable Impedance Control", IJRR 2011.
"""

from pi2jax import _runtime  # noqa: F401  (XLA flags before JAX initialises)
from pi2jax._runtime import enable_compilation_cache  # noqa: F401  (JAX's persistent cache, for your scripts)

__version__ = "0.1.0"
