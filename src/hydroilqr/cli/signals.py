"""Signals during a solve: the first SIGTERM or Ctrl-C asks the solve to stop with the best so
far (status ``interrupted``, written like any result); a second one exits at once."""

from __future__ import annotations

import contextlib
import signal
import threading

from hydroilqr.core.result import SolveStatus

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class SignalStop:
    """An iteration callback that answers :attr:`SolveStatus.INTERRUPTED` once a signal came.

    Wraps ``inner`` (e.g. the ``--verbose`` table): its answer is returned otherwise, and the
    portfolio's ``member`` name is passed on to it.

    Attributes:
        signum: The signal that asked to stop (None until one did).
    """

    def __init__(self, inner=None) -> None:
        self.inner = inner
        self.signum: int | None = None

    @property
    def member(self) -> str:
        return getattr(self.inner, "member", "")

    @member.setter
    def member(self, name: str) -> None:
        if self.inner is not None and hasattr(self.inner, "member"):
            self.inner.member = name

    @property
    def exit_status(self) -> int:
        """128 + the signal's number (130 for Ctrl-C, 143 for SIGTERM), or 0."""
        return 0 if self.signum is None else 128 + self.signum

    def __call__(self, record):
        answer = self.inner(record) if self.inner is not None else None
        return SolveStatus.INTERRUPTED if self.signum is not None else answer


@contextlib.contextmanager
def stop_on_signal(inner=None):
    """Yields a :class:`SignalStop`; meanwhile the first SIGINT or SIGTERM only sets its
    ``signum``, a second one raises as usual (KeyboardInterrupt, or SystemExit(143) for
    SIGTERM). The previous handlers are restored on exit."""
    stop = SignalStop(inner)
    if threading.current_thread() is not threading.main_thread():
        yield stop  # signal handlers can only be set from the main thread
        return

    def handler(signum, frame):
        if stop.signum is not None:  # the second signal: out now
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise SystemExit(128 + signum)
        stop.signum = signum

    previous = {s: signal.signal(s, handler) for s in _SIGNALS}
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
