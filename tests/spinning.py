"""Spinning an rclpy executor until something holds: the one `spin_until` of the DDS tests."""

from __future__ import annotations

import time
from typing import Callable


def spin_until(executor, done: Callable[[], object], timeout_s: float, what: str = "condition",
               each: Callable[[], None] = lambda: None, describe: Callable[[], str] = lambda: "") -> None:
    """Spin executor (5 ms at a time, calling each() after every spin) until done(); an
    AssertionError naming what (and describe()) after timeout_s of wall time."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}{describe()}")
        executor.spin_once(timeout_sec=0.005)
        each()
