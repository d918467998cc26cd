"""Waiting until a serving thread has caught up with what was sent to it.

The simulated CAN motors (``robot/sim.py``) and the fake serial board
(``robot/fakeboard.py``) each serve their link on a thread of their own; a test that
reads their state after a take must first know that every frame sent before has been
handled.  A poll of the link that finds nothing *began* after those frames were sent,
so one more empty poll than at the start of the wait means the thread has caught up,
however late a loaded machine runs it.
"""

from __future__ import annotations

import threading


class IdlePolls:
    """Counts a serving thread's empty polls; :meth:`wait` waits for one more."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._empty = 0

    def empty_poll(self) -> None:
        """The serving thread found the link empty."""
        with self._cond:
            self._empty += 1
            self._cond.notify_all()

    def stopped(self) -> None:
        """The serving thread ends: wake every waiter."""
        with self._cond:
            self._cond.notify_all()

    def wait(self, thread: threading.Thread, timeout: float) -> bool:
        """True once ``thread`` has polled the link empty again (or ended); False on timeout."""
        with self._cond:
            n = self._empty
            return self._cond.wait_for(lambda: self._empty > n or not thread.is_alive(), timeout)
