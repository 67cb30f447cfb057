"""SIGTERM and SIGINT during a training run: a flag the loop acts on where stopping loses
nothing, and `Interrupted`, the one-line stop that tells how to resume."""

from __future__ import annotations

import signal
from typing import Any

from .runners import Aborted


class Interrupted(RuntimeError):
    """Training stopped on SIGTERM/SIGINT after writing a checkpoint."""


class SignalFlag:
    """Turns SIGTERM/SIGINT into a flag the loop checks between generations, and calls
    `on_signal` (the evaluator's stop, which aborts a running generation at its next step)."""

    def __init__(self, on_signal: Any = None) -> None:
        self.signum: int | None = None
        self.previous: dict[int, Any] = {}
        self.on_signal = on_signal

    def __enter__(self) -> SignalFlag:
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                self.previous[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not in the main thread
                pass
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is not None:  # second signal: give up at once
            raise KeyboardInterrupt
        self.signum = signum
        if self.on_signal is not None:
            self.on_signal()

    def raise_if_set(self) -> None:
        """Raise `Aborted("signal")` if a signal came (a point where stopping loses nothing)."""
        if self.signum is not None:
            raise Aborted("signal")

    def check(self, where: str) -> None:
        """Raise `Interrupted` (its message: the signal and `where`) if a signal came."""
        if self.signum is not None:
            raise Interrupted(f"stopped by signal {self.signum} {where}")

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
