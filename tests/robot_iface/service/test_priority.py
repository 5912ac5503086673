"""``ControlPriority``: bulk work steps aside for a periodic loop that is due."""

from __future__ import annotations

import math
import threading
import time

import pytest

from robot_iface.service import CONTROL_PRIORITY, ControlPriority


def test_pause_returns_at_once_when_no_loop_is_due() -> None:
    prio = ControlPriority()
    t0 = time.monotonic()
    for _ in range(1000):
        prio.pause()
    assert prio.pauses == 0 and time.monotonic() - t0 < 1.0
    prio.due(time.monotonic() + 60.0)  # due later: still no pause
    prio.pause()
    assert prio.pauses == 0


def test_pause_waits_for_a_due_loop_until_it_ran_and_at_most_max_pause() -> None:
    prio = ControlPriority(max_pause_s=0.2)
    prio.due(time.monotonic())  # a loop (this thread) is due and never runs
    t0 = time.monotonic()
    prio.pause()
    assert 0.19 <= time.monotonic() - t0 < 2.0 and prio.pauses == 1  # bounded
    prio.ran()
    assert prio._next == math.inf

    prio = ControlPriority(max_pause_s=5.0)
    registered = threading.Event()

    def loop() -> None:
        prio.due(time.monotonic())  # due now; it runs 0.1 s later
        registered.set()
        time.sleep(0.1)
        prio.ran()

    t = threading.Thread(target=loop)
    t.start()
    assert registered.wait(5)
    t0 = time.monotonic()
    prio.pause()  # waits for the loop, not for max_pause_s
    waited = time.monotonic() - t0
    t.join()
    assert 0.0 < waited < 2.0 and prio.pauses == 1


def test_a_loop_sleeping_through_the_gate_makes_a_bulk_thread_pause_for_it() -> None:
    prio = ControlPriority(max_pause_s=0.05)
    stop = threading.Event()
    woke: list[float] = []

    def loop() -> None:
        last = time.monotonic()
        while not stop.is_set():
            prio.sleep_until(last + 0.01)
            last = time.monotonic()
            woke.append(last)

    t = threading.Thread(target=loop)
    t.start()
    t_end = time.monotonic() + 1.0
    n = 0
    while time.monotonic() < t_end:  # bulk Python work, pausing between slices
        sum(i * i for i in range(200))
        prio.pause()
        n += 1
    stop.set()
    t.join()
    assert prio.pauses >= 5 and len(woke) >= 20 and n > 0
    assert prio._next == math.inf  # the loop is gone: nothing is due


def test_bad_parameters_are_refused() -> None:
    for kwargs in ({"max_pause_s": 0.0}, {"max_pause_s": math.inf}, {"poll_s": 1.0}):
        with pytest.raises(ValueError):
            ControlPriority(**kwargs)
    assert isinstance(CONTROL_PRIORITY, ControlPriority)
