"""A training run's settings: :class:`RunConfig`, frozen and checked in one place, and its JSON
form, the ``config`` that a run's checkpoint keeps (``python -m pi2jax.train``).

    cfg = RunConfig(task="phantom_viapoint", seeds=4, method="pibb")
    cfg.replace(updates=200).to_json()            # {"task": "phantom_viapoint", "seed": 0, ...}
    RunConfig.from_json(meta["config"], where="runs/x/checkpoint.npz")

Imports the standard library and the registries of engines and methods only (nothing that starts
JAX), so that the command line checks its arguments with it at once. :data:`BOUNDS` holds the
integer settings' ranges, which the command line's flags read.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pi2jax.base import error_spec
from pi2jax.engines import ENGINES
from pi2jax.methods import METHODS

SEED_MAX = 2**32 - 1  # a seed is a uint32 (jax.random.PRNGKey)
BOUNDS = {  # field: (smallest, largest or None), for the fields that are integers
    "seed": (0, SEED_MAX),
    "seeds": (1, 4096),
    "n_rollouts": (2, None),  # new roll-outs per update: PI² weighs at least two
    "n_elite": (0, None),
    "updates": (1, None),
}
OLD_DEFAULTS = {"seeds": 1, "method": "pi2", "randomize": "none"}  # what checkpoints from before these keys ran
OLD_KEYS = {"optimizer": "method"}  # a key's earlier name: the name it has now


class ConfigError(ValueError):
    """A setting :class:`RunConfig` refuses: ``field``, its ``value`` and the ``rule`` it breaks;
    its message is one line, ``field = value: rule``."""

    def __init__(self, field: str, value, rule: str):
        super().__init__(f"{field} = {value!r}: {rule}")
        self.field, self.value, self.rule = field, value, rule


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _int_rule(field: str) -> tuple:
    """(check, rule) of an integer field of :data:`BOUNDS`."""
    lo, hi = BOUNDS[field]
    if hi is None:
        return (lambda v: _is_int(v) and v >= lo), f"must be an integer >= {lo}"
    return (lambda v: _is_int(v) and lo <= v <= hi), f"must be an integer from {lo} to {hi}"


def _is_randomization(value) -> bool:
    try:
        return isinstance(value, str) and error_spec.canonical(value) == value
    except ValueError:
        return False


def _or_none(check_rule: tuple) -> tuple:
    check, rule = check_rule
    return (lambda v: v is None or check(v)), f"{rule}, or None for the task's own"


@dataclass(frozen=True)
class RunConfig:
    """What one training run is: its task (a name of ``pi2jax.tasks.TASKS`` or
    ``module.path:function``), the first seed and the number of learners (seeds
    ``seed..seed+seeds-1``), the new roll-outs and elites per update (None: the task's own),
    whether the gain weights are clipped too, the engine that runs the roll-outs, the number of
    updates and the update method (names of ``pi2jax.engines.ENGINES`` and
    ``pi2jax.methods.METHODS``, or ``module.path:Class``), and the model errors its noisy roll-outs
    draw (the canonical text of :mod:`pi2jax.base.error_spec`, "none": nominal roll-outs).

    Checked when made (also by :meth:`replace`): a bad value is a :class:`ConfigError`, a
    ValueError of one line that names the field, the value and the rule."""

    task: str
    seed: int = 0
    seeds: int = 1
    n_rollouts: int | None = None
    n_elite: int | None = None
    bound_gain_weights: bool = False
    engine: str | None = None
    updates: int = 100
    method: str | None = None
    randomize: str = error_spec.NONE

    def __post_init__(self):
        rules = {
            "task": (lambda v: isinstance(v, str) and v != "",
                     "must be a task's name or module.path:function (a non-empty string)"),
            "seed": _int_rule("seed"),
            "seeds": _int_rule("seeds"),
            "n_rollouts": _or_none(_int_rule("n_rollouts")),
            "n_elite": _or_none(_int_rule("n_elite")),
            "bound_gain_weights": (lambda v: isinstance(v, bool), "must be True or False"),
            "engine": _or_none((ENGINES.knows, f"must be one of {ENGINES.choices()}")),
            "updates": _int_rule("updates"),
            "method": _or_none((METHODS.knows, f"must be one of {METHODS.choices()}")),
            "randomize": (_is_randomization, "must be the canonical text of a randomisation "
                          "(KIND=VALUE,... in the kinds' order, e.g. 'mass=0.2,delay=2', or 'none')"),
        }
        for name, (ok, rule) in rules.items():
            if not ok(getattr(self, name)):
                raise ConfigError(name, getattr(self, name), rule)
        if self.seed + self.seeds - 1 > SEED_MAX:
            raise ConfigError("seeds", self.seeds, f"with seed = {self.seed} the last learner's seed "
                              f"goes past the largest seed, {SEED_MAX} (seed + seeds - 1 must be "
                              f"<= {SEED_MAX})")

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The fields, in order: the keys of :meth:`to_json`."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes) -> RunConfig:
        """The config with ``changes`` ({field: value}), checked as a new one is."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict:
        """{field: value} of every field, in order (JSON types only): a checkpoint's config."""
        return {name: getattr(self, name) for name in self.keys()}

    @classmethod
    def from_json(cls, data, where: str = "RunConfig.from_json", *, built: bool = False) -> RunConfig:
        """The config that :meth:`to_json` gave, read strictly: a key missing or unknown, or a
        value of another type or out of its range, is a ValueError of one line that begins with
        ``where`` (e.g. the checkpoint's path). What older checkpoints hold is read as they meant
        it: no "seeds" is one learner, no "method" a PI² run, and "optimizer" is "method".
        built: the config of a run whose task was built (a checkpoint's), whose n_rollouts,
        n_elite, engine and method are the task's, not None."""
        if not isinstance(data, dict):
            raise ValueError(f"{where}: its config is a {type(data).__name__}, not a JSON object")
        data = dict(data)
        for old, new in OLD_KEYS.items():
            if old in data:
                if new in data:
                    raise ValueError(f"{where}: its config has both {old!r} and {new!r}, one key's "
                                     "old and new names")
                data[new] = data.pop(old)
        data = {**OLD_DEFAULTS, **data}
        unknown = sorted(set(data) - set(cls.keys()), key=str)
        if unknown:
            raise ValueError(f"{where}: its config has the unknown key {unknown[0]!r} (a run "
                             f"config's keys: {', '.join(cls.keys())})")
        for name in cls.keys():
            if name not in data:
                raise ValueError(f"{where}: its config lacks {name!r}")
        try:
            config = cls(**data)
            for name in ("n_rollouts", "n_elite", "engine", "method"):
                if built and data[name] is None:
                    raise ConfigError(name, None, "a run's config holds what its task ran with")
        except ConfigError as err:
            raise ValueError(f"{where}: its config has {err.field} = {err.value!r}, which no run has "
                             f"({err.rule})") from None
        return config
