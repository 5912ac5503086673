"""Periodic control loops before bulk work, inside one Python process.

A control loop that shares its process with the service (``artimap serve --sim``, a robot
driver next to the map) shares the interpreter lock with the query threads. When they
saturate it, a thread that wakes up waits its turn behind every other thread that wants
the lock, a switch interval (5 ms) each: under a saturating query load the benchmark's
100 Hz loop lost a fifth to a half of its time in stops over 100 ms. No operating-system
priority helps: the lock, not the CPU, is what it waits for.

``ControlPriority`` makes the bulk work step aside. A control loop announces when it will
next run (``sleep_until``, or ``due``/``ran``); bulk work (streaming query solutions,
``SparqlEngine``) calls ``pause`` between slices of a few solutions, and once a loop is due,
``pause`` sleeps (releasing the lock) until that loop has run, at most ``max_pause_s``.
So a due loop waits for one slice of bulk work, not for every thread in turn.

``CONTROL_PRIORITY`` is the process's instance (the lock is per process).
"""

from __future__ import annotations

import math
import threading
import time

__all__ = ["CONTROL_PRIORITY", "ControlPriority"]


class ControlPriority:
    """Cooperative priority of periodic loops over bulk work in one process.

    Parameters
    ----------
    max_pause_s : longest one ``pause`` waits for a due loop, seconds (bounds what the bulk
        work loses to a loop that does not come back).
    poll_s : sleep between two looks while pausing, seconds.
    """

    def __init__(self, *, max_pause_s: float = 0.02, poll_s: float = 0.0002) -> None:
        if not (math.isfinite(max_pause_s) and max_pause_s > 0):
            raise ValueError(f"max_pause_s must be > 0 seconds (got {max_pause_s})")
        if not (math.isfinite(poll_s) and 0 < poll_s <= max_pause_s):
            raise ValueError(f"poll_s must lie in (0, max_pause_s] (got {poll_s})")
        self.max_pause_s = max_pause_s
        self.poll_s = poll_s
        self._lock = threading.Lock()
        self._due: dict[int, float] = {}  # loop (thread id) -> when it runs next (monotonic)
        self._next = math.inf  # the earliest of _due
        #: pauses that waited for a loop, and their total time, seconds
        self.pauses = 0
        self.paused_s = 0.0

    # control loops --------------------------------------------------------------------------
    def due(self, at_s: float) -> None:
        """The calling loop runs next at ``at_s`` (``time.monotonic``)."""
        with self._lock:
            self._due[threading.get_ident()] = float(at_s)
            self._next = min(self._due.values())

    def ran(self) -> None:
        """The calling loop is running (no longer waiting for the interpreter)."""
        with self._lock:
            self._due.pop(threading.get_ident(), None)
            self._next = min(self._due.values(), default=math.inf)

    def sleep_until(self, at_s: float) -> None:
        """Sleep until ``at_s`` (``time.monotonic``) with priority over bulk work on waking."""
        self.due(at_s)
        try:
            left = at_s - time.monotonic()
            if left > 0:
                time.sleep(left)
        finally:
            self.ran()

    # bulk work ------------------------------------------------------------------------------
    def pause(self) -> None:
        """Between two slices of bulk work: if a loop is due, let it run first."""
        if time.monotonic() < self._next:
            return
        t0 = time.monotonic()
        t_end = t0 + self.max_pause_s
        while self._next <= time.monotonic() < t_end:
            time.sleep(self.poll_s)
        self.pauses += 1
        self.paused_s += time.monotonic() - t0


#: The process's instance: the service's query threads pause for the loops registered here.
CONTROL_PRIORITY = ControlPriority()
