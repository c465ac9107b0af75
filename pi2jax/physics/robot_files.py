"""Where the MJCF models of ``robots/`` are, in a source checkout and after ``pip install .``."""

from __future__ import annotations

import importlib.resources
from pathlib import Path


def robot_path(name: str) -> Path:
    """Path of ``robots/<name>`` (e.g. ``"phantom.xml"``), from any working directory."""
    try:
        installed = importlib.resources.files("pi2jax.robots") / name
        if installed.is_file():
            return Path(str(installed))
    except ModuleNotFoundError:
        pass
    source = Path(__file__).resolve().parents[2] / "robots" / name  # pi2jax/physics/ -> the checkout
    if source.is_file():
        return source
    raise FileNotFoundError(f"robot model {name!r} not found (looked in the installed package and {source.parent})")
