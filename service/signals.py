"""A stop asked for by SIGINT, SIGTERM or another thread, waited for in the main thread.

The kernel hands a signal sent to a process to any of its threads that does not block it:
to the main thread if it has no signal pending, else to another one, e.g. one of zenoh's.
Ctrl-C sends SIGINT to every process of the terminal's foreground group, and the supervisor
then sends SIGTERM to its workers, so a worker often receives a second signal while the first
is still pending, and that one lands on a zenoh thread. Python then only records it: its
handler runs in the main thread once that thread executes Python code again, which a main
thread blocked in ``threading.Event.wait()`` (a lock wait) never does.

:class:`StopRequest` waits in ``select`` on a socket that :func:`signal.set_wakeup_fd` makes
the C-level handler write to, whichever thread takes the signal, so the main thread wakes at
once. Its handlers only set a flag and write a byte: a handler that takes a lock (as
``threading.Event.set`` does) can deadlock, since it runs between two bytecodes of the main
thread, possibly while that thread holds the same lock.
"""

from __future__ import annotations

import math
import select
import signal
import socket
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from types import FrameType
from typing import Final

STOP_SIGNALS: Final = (signal.SIGINT, signal.SIGTERM)
"""The signals that stop a process of the service."""
RECHECK_S: Final = 0.5
"""Longest a wait sleeps in ``select`` before it runs Python code again [s]: a backstop, so that
a signal recorded without a wake-up still has its handler run."""


class StopRequest:
    """A flag set once to ask for a stop, from a signal handler or from any thread.

    Use :meth:`handling_signals` (in the main thread) to have SIGINT and SIGTERM set it.
    """

    def __init__(self) -> None:
        self._read, self._write = socket.socketpair()
        self._read.setblocking(False)
        self._write.setblocking(False)
        self._requested = False

    def request(self) -> None:
        """Ask for the stop; safe in a signal handler (no lock) and from any thread."""
        self._requested = True
        with suppress(OSError):  # the socket is full (a wake-up is already waiting) or closed
            self._write.send(b"\0")

    def is_set(self) -> bool:
        """Whether the stop was asked for."""
        return self._requested

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until the stop is asked for, or ``timeout`` [s] passes; whether it was."""
        deadline = math.inf if timeout is None else time.monotonic() + timeout
        while not self._requested:
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            readable, _, _ = select.select([self._read], [], [], min(left, RECHECK_S))
            if readable:
                self._drain()
        return self._requested

    def _drain(self) -> None:
        try:
            while self._read.recv(4096):
                pass
        except (BlockingIOError, InterruptedError):
            pass

    @contextmanager
    def handling_signals(self, signals: Sequence[signal.Signals] = STOP_SIGNALS) -> Iterator[None]:
        """Let ``signals`` set this request for the duration of the block (main thread only).

        Their previous handlers and the previous wake-up fd are restored on exit, unless a
        stop was asked for: the signals are then ignored from there on (the process is on its
        way out, and a late second signal, such as the supervisor's SIGTERM after Ctrl-C's
        SIGINT, must not end it with a ``KeyboardInterrupt`` or its default action).
        """

        def on_signal(_signum: int, _frame: FrameType | None) -> None:
            self.request()

        previous_fd = signal.set_wakeup_fd(self._write.fileno(), warn_on_full_buffer=False)
        previous = {s: signal.signal(s, on_signal) for s in signals}
        try:
            yield
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, signal.SIG_IGN if self._requested else handler)
            signal.set_wakeup_fd(previous_fd)

    def close(self) -> None:
        """Release the sockets (after :meth:`handling_signals` has ended)."""
        self._read.close()
        self._write.close()
