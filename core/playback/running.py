"""Process-wide state of the playback engines running now (split off :mod:`core.playback.engine`).

Two things belong to the process, not to one engine: the interpreter's GIL
switch interval, lowered while any engine runs and restored by the last one
to stop, and the set of engines started and not shut down, which
:func:`shut_down_running_engines` stops on an interrupt no command handled.
Separate from the engine class because it is shared bookkeeping across all
engines (module globals under a lock), not the behaviour of one.
"""

from __future__ import annotations

import sys
import threading
import weakref
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from core.playback.engine import PlaybackEngine

#: GIL switch interval while an engine runs: with the default 5 ms, any other
#: thread running pure Python (GUI, skeleton source, preview rendering) can
#: delay the loop's wake-up by up to 5 ms; 0.5 ms brings that to about 0.7 ms.
SWITCH_INTERVAL_S = 0.0005

# Engines running now, and the switch interval from before the first one started:
# the last engine to stop restores it (the setting is process-wide).
_switch_lock = threading.Lock()
_switch_users = 0
_switch_saved = 0.005


def _acquire_switch_interval() -> None:
    global _switch_users, _switch_saved
    with _switch_lock:
        if _switch_users == 0:
            _switch_saved = sys.getswitchinterval()
            sys.setswitchinterval(min(_switch_saved, SWITCH_INTERVAL_S))
        _switch_users += 1


def _release_switch_interval() -> None:
    global _switch_users
    with _switch_lock:
        _switch_users = max(0, _switch_users - 1)
        if _switch_users == 0:
            sys.setswitchinterval(_switch_saved)


#: Engines started in this process and not shut down: what :func:`shut_down_running_engines` stops.
_RUNNING: "weakref.WeakSet[PlaybackEngine]" = weakref.WeakSet()


def shut_down_running_engines(reason: str) -> int:
    """Emergency-stop and shut down every engine of this process still running; returns how many.

    The command line's last line of defence: an interrupt (Ctrl-C, SIGTERM, SIGHUP) that lands
    where no command handles it (between two statements of a command's setup) would otherwise end
    the process with the engine thread killed and the servos holding their goals under torque.
    """
    engines = list(_RUNNING)
    for engine in engines:
        try:
            engine.emergency_stop_sync(reason)
        finally:
            engine.shutdown()
    return len(engines)
