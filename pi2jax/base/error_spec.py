"""The text of a randomisation, ``"mass=0.2,torque=0.1,delay=2,per=update"``: what ``--randomize``
takes and a run's config records. The standard library only, so a command line checks it before
JAX starts.

The kinds and what they mean: :mod:`pi2jax.physics.model_errors`. ``per``: ``rollout`` (default),
each noisy roll-out draws its own errors; ``update``, the K noisy roll-outs of an update share one
draw (common random numbers: they differ by their exploration only), a new one each update.
``models``: M (default 1), each noisy sample runs in M models and is weighed by its mean cost over
them (K M roll-outs an update).
"""

from __future__ import annotations

import math

KINDS = ("mass", "joint_damping", "joint_friction", "object_damping", "object_friction",
         "object_stiffness", "torque", "gravity", "delay")
MAX_DELAY = 50  # control steps: the largest delay buffer a task may ask for
NONE = "none"
DRAWS = ("rollout", "update")  # per=...: one draw per noisy roll-out, or one per update
MAX_MODELS = 64  # models=M: the models each noisy sample runs in


def check(kind: str, value):
    """``value`` of ``kind`` as a float (``per``: one of DRAWS); ValueError (one line) for an
    unknown kind, a relative half-width outside [0, 1) or a delay that is not a whole number of
    steps from 0 to MAX_DELAY."""
    if kind == "per":
        if value not in DRAWS:
            raise ValueError(f"randomize: per must be one of {', '.join(DRAWS)}, got {value!r}")
        return value
    if kind == "models":
        whole = isinstance(value, int) and not isinstance(value, bool)
        m = value if whole else int(value) if isinstance(value, str) and value.isdigit() else None
        if m is None or not 1 <= m <= MAX_MODELS:
            raise ValueError(f"randomize: models must be a whole number from 1 to {MAX_MODELS}, "
                             f"got {value!r}")
        return m
    if kind not in KINDS:
        raise ValueError(f"randomize: no model error {kind!r}; the kinds: {', '.join(KINDS)}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"randomize: {kind} must be a number, got {value!r}") from None
    if kind == "delay":
        if not (math.isfinite(x) and x == int(x) and 0 <= x <= MAX_DELAY):
            raise ValueError(f"randomize: delay must be a whole number of control steps from 0 to "
                             f"{MAX_DELAY}, got {value!r}")
    elif not (math.isfinite(x) and 0 <= x < 1):
        raise ValueError(f"randomize: {kind} is a relative half-width and must be in [0, 1), "
                         f"got {value!r}")
    return x


def parse(text: str) -> dict:
    """``"mass=0.2,torque=0.1,delay=2"`` as {kind: float} (checked by :func:`check`); ``""`` or
    ``"none"`` as {}. ValueError (one line) for a malformed item or a kind given twice."""
    if not isinstance(text, str):
        raise ValueError(f"randomize must be text such as 'mass=0.2,delay=2', got {text!r}")
    text = text.strip()
    if text in ("", NONE):
        return {}
    out = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"randomize: {item.strip()!r} is not KIND=VALUE (e.g. mass=0.2,delay=2)")
        if name in out:
            raise ValueError(f"randomize: {name} is given twice")
        out[name] = check(name, value.strip())
    return out


def text(values: dict) -> str:
    """The canonical text of {kind: value}: the kinds in :data:`KINDS` order, zeros left out, then
    ``per=update`` and ``models=M`` where so; "none" for no error. What a run's config records and a resume
    compares."""
    for k in values:
        check(k, values[k])
    items = [(k, float(values[k])) for k in KINDS if k in values and float(values[k])]
    if not items:
        return NONE
    per = [f"per={values['per']}"] if values.get("per", DRAWS[0]) != DRAWS[0] else []
    models = [f"models={int(values['models'])}"] if int(values.get("models", 1)) != 1 else []
    return ",".join([*(f"{k}={int(v)}" if k == "delay" else f"{k}={v!r}" for k, v in items),
                     *per, *models])


def canonical(spec: str) -> str:
    """The canonical text of a randomisation's text (ValueError, one line, if it is not one)."""
    return text(parse(spec))
