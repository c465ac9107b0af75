"""What the command lines share: a parser whose errors are one line, integer arguments with bounds,
one-line errors, and the CPU set-up a command makes before JAX starts."""

from __future__ import annotations

import argparse
import sys


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def bounded_int(minimum: int, maximum: int | None = None):
    """An argparse type: an integer in [minimum, maximum]."""

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum}, got {value}")
        return value

    return parse


def error(prog: str, message: str) -> int:
    """Print ``prog: error: message`` on stderr, on one line (a message's first); returns 2."""
    lines = str(message).strip().splitlines()
    print(f"{prog}: error: {lines[0] if lines else 'failed'}", file=sys.stderr)
    return 2


def setup_cpu() -> None:
    """The commands' JAX settings (:func:`pi2jax.configure_cpu`), made before JAX starts. Called from
    a process where JAX already runs (a test, a notebook), it keeps that process's settings.
    Raises ValueError (one line) for an unusable JAX_NUM_CPU_DEVICES."""
    from pi2jax._runtime import backend_started, configure_cpu

    if not backend_started():
        configure_cpu()
