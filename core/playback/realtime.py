"""Real-time scheduling for a loop thread (Linux ``SCHED_FIFO`` / ``SCHED_RR``).

A 100 Hz Python loop keeps its deadlines on a loaded machine only when its
thread is scheduled ahead of ordinary processes: under normal priority a
compiler or a test suite on the same cores delays its wake-ups by
milliseconds (see ``docs/playback.md``, "Measured"). ``sched_setscheduler(0,
...)`` applies to the calling *thread* on Linux, so the engine asks for it
from its own loop thread. It needs root, ``CAP_SYS_NICE`` or an ``rtprio``
limit (``/etc/security/limits.conf``); where refused, the loop runs at normal
priority and says so.

``SCHED_RESET_ON_FORK`` is added so that a process started from such a
thread does not inherit the real-time policy.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

#: Priority of the playback engine's loop thread (1..99; the kernel's own
#: threads, e.g. interrupt handlers, run at 50). Its watchdog runs one above.
ENGINE_PRIORITY = 10


@dataclass(frozen=True)
class RealtimeStatus:
    """What a thread asked for and got.

    ``state`` is ``"granted"``, ``"refused"`` or ``"off"`` (not asked);
    ``detail`` says which policy and priority, or why it was refused.
    """

    state: str
    detail: str

    @property
    def granted(self) -> bool:
        return self.state == "granted"

    def __str__(self) -> str:
        return f"{self.state} ({self.detail})" if self.detail else self.state


OFF = RealtimeStatus("off", "not requested")


def request_realtime(priority: int = ENGINE_PRIORITY, policy: str = "fifo") -> RealtimeStatus:
    """Put the calling thread in ``SCHED_FIFO`` (or ``"rr"``: ``SCHED_RR``) at ``priority``.

    Returns
    -------
    RealtimeStatus
        ``granted`` with the policy, or ``refused`` with the operating system's reason.
    """
    name = {"fifo": "SCHED_FIFO", "rr": "SCHED_RR"}.get(policy)
    if name is None:
        raise ValueError(f"policy must be 'fifo' or 'rr', got {policy!r}")
    const = getattr(os, name, None)
    if const is None or not hasattr(os, "sched_setscheduler"):
        return RealtimeStatus("refused", f"{name} is not available on this system")
    flags = const | getattr(os, "SCHED_RESET_ON_FORK", 0)
    try:
        os.sched_setscheduler(0, flags, os.sched_param(int(priority)))
    except PermissionError:
        return RealtimeStatus("refused", f"{name} not permitted (needs root, CAP_SYS_NICE or an rtprio limit)")
    except OSError as exc:
        return RealtimeStatus("refused", f"{name} failed: {exc.strerror or exc}")
    return RealtimeStatus("granted", f"{name} priority {int(priority)}")
