"""Polling until a condition holds: the shared wait of tests on threads, sockets and subprocesses.

One helper instead of a copy in each test file. It only sleeps between polls and
processes no Qt events: a test that waits on the Qt event loop keeps its own
helper (``_wait`` in ``tests/test_app_estop_dialogs.py``) or uses
``qtbot.waitUntil``.
"""

from __future__ import annotations

from typing import Callable

from core.game.modes import wait_for


def wait_until(condition: Callable[[], object], timeout_s: float, interval_s: float = 0.005) -> bool:
    """Poll ``condition()`` until it holds or ``timeout_s`` has passed.

    Parameters
    ----------
    condition : callable
        Called with no arguments; its truth value is what counts.
    timeout_s : float
        Seconds to keep polling. The wait ends as soon as the condition holds, so a
        generous timeout only bounds a failure (the suite runs on loaded machines).
    interval_s : float
        Sleep (s) between polls.

    Returns
    -------
    bool
        True as soon as ``condition()`` holds; after the timeout, whether it holds
        at one last call.
    """
    return wait_for(condition, timeout_s, interval_s)      # the project's own poll (no Qt loop)
