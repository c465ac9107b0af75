"""A command's SIGINT and SIGTERM: at once during start-up, after the current update once it
learns, never in the middle of a write that must not be cut short (:class:`Signals`).

Standard library only: the command installs it before anything heavy is imported.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading


class Interrupted(BaseException):
    """A SIGINT or SIGTERM during start-up, raised by :class:`Signals`' handler."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class Signals:
    """SIGINT and SIGTERM for the whole of a command's ``main`` (``python -m pi2jax.train``'s,
    named ``prog``): a context manager that installs their
    handler and restores the previous ones.

    During start-up (imports, checks, compilation) a signal stops the run at once, except inside
    :meth:`held` (writes that must not be cut short), where it does so at the block's end: with
    ``exit_at_once`` (the command) the process ends there, with the start-up message and exit code
    130, as it would on SIGKILL, which start-up is made to survive (an exception raised from a
    signal handler can surface anywhere: in a garbage-collector callback, or wrapped by an import,
    as a traceback); without it (``main`` called in a caller's process) it raises
    :class:`Interrupted`. From :meth:`defer` on (the updates, the final writes) a signal is only
    recorded in :attr:`received`, for the loop to stop after the current update."""

    def __init__(self, prog: str, exit_at_once: bool = False):
        self.prog = prog  # the command, for the start-up message
        self.received: list[int] = []
        self.exit_at_once, self.then = exit_at_once, ""  # then: what the start-up message adds
        self._raising, self._held, self._previous = True, 0, {}
        self.cleanup = None  # called before a start-up stop ends the process (the lock's release)

    def __enter__(self) -> Signals:
        if threading.current_thread() is threading.main_thread():  # only there can Python set them
            for s in (signal.SIGINT, signal.SIGTERM):
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            # the command ends now: a signal while Python shuts down must not print a traceback
            signal.signal(s, signal.SIG_IGN if self.exit_at_once else handler)

    def _handle(self, signum, frame) -> None:
        self.received.append(signum)
        if self._raising and not self._held:
            self._stop(signum)

    def start_up_message(self, signum: int) -> str:
        name = signal.Signals(signum).name
        return f"{self.prog}: {name} during start-up: stopped before the first update{self.then}"

    def _stop(self, signum: int) -> None:
        if self.exit_at_once:
            if self.cleanup is not None:  # a new run that wrote nothing leaves no directory or lock
                with contextlib.suppress(Exception):
                    self.cleanup()
            os.write(2, (self.start_up_message(signum) + "\n").encode())  # not print: no reentrancy
            os._exit(130)
        raise Interrupted(signum)

    @contextlib.contextmanager
    def held(self):
        self._held += 1
        try:
            yield
        finally:
            self._held -= 1
        if self.received and self._raising and not self._held:
            self._stop(self.received[0])

    def defer(self) -> None:
        self._raising = False

    @property
    def name(self) -> str:
        return signal.Signals(self.received[0] if self.received else signal.SIGINT).name  # SIGINT: process 0's
