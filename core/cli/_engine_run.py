"""Running a started playback engine from a command (``play``, ``mirror``) until it ends, always safely.

Whatever happens (the time is up, an e-stop latches, Ctrl-C, a second Ctrl-C
during the category-1 hold, SIGTERM or SIGHUP, or an engine thread that no longer
answers), the run ends with torque off on the servos: through the engine when
it answers, else through the emergency path
(:meth:`~core.playback.emergency.EngineEmergency.force_torque_off`), and with
a clear message instead of a ``TimeoutError`` traceback.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from concurrent.futures import TimeoutError as FutureTimeout
from contextlib import contextmanager
from typing import Callable, Iterator

#: How long a command waits for the engine thread before taking the emergency path (s).
ANSWER_S = 5.0


class EngineRunResult:
    """How a run ended: the final state, Ctrl-C, and whether the engine thread got stuck."""

    def __init__(self, state, interrupted: bool, stuck: bool, messages: list[str]):
        self.state = state
        self.interrupted = interrupted
        self.stuck = stuck
        self.messages = messages

    def __iter__(self):               # (state, interrupted), as drive_engine returned before
        return iter((self.state, self.interrupted))

    def exit_code(self) -> int:
        """130 after Ctrl-C, 1 after an e-stop, a fatal fault or a stuck engine, else 0."""
        if self.interrupted:
            return 130
        st = self.state
        return 1 if self.stuck or st.estop_latched or any(f.fatal for f in st.fault_log) else 0


def await_engine(engine, future, what: str, timeout: float = ANSWER_S):
    """``future.result(timeout)``; a stuck engine thread becomes a torque-off and a clear error.

    Raises
    ------
    PlaybackError
        The engine thread did not carry ``what`` out in time (the servos were
        torqued off through the emergency path first).
    """
    from core.playback.commands import PlaybackError

    try:
        return future.result(timeout)
    except FutureTimeout:
        engine.force_torque_off(f"{what}: the engine thread did not answer within {timeout:g} s")
        raise PlaybackError(f"the engine thread did not carry out {what} within {timeout:g} s "
                            f"(it is stuck {engine.safety.activity}); the servos were torqued off through "
                            "the emergency path") from None


def drive_engine(engine, seconds: float | None, status_every: float, status_line: Callable,
                 before_rest: Callable[[], None] = lambda: None, shutdown_timeout: float = 2.0,
                 poll: Callable | None = None) -> EngineRunResult:
    """Run a started engine until ``seconds`` pass (None: until Ctrl-C) or an e-stop latches.

    Prints ``status_line(state)`` every ``status_every`` s (0: never); ``poll(state)``
    (optional) is called each time round and ends the run when it returns True. At the end
    ``before_rest()`` runs (e.g. stop feeding live targets), then the robot eases
    to rest; Ctrl-C (or SIGTERM, SIGHUP) is an emergency stop. A latched category-1 stop
    is given time to finish its hold before the sinks close; the engine is shut
    down (waiting ``shutdown_timeout`` for its thread); a second Ctrl-C cuts the
    hold short with torque off at once.
    """
    interrupted = False
    messages: list[str] = []
    with stop_signals_as_interrupt():
        try:
            start = time.monotonic()
            next_status = start + status_every if status_every > 0 else float("inf")
            while seconds is None or time.monotonic() - start < seconds:
                state = engine.state
                if state.estop_latched:
                    break
                if poll is not None and poll(state):
                    break
                now = time.monotonic()
                if now >= next_status:
                    print(status_line(state), flush=True)
                    next_status = now + status_every
                time.sleep(0.02)
            before_rest()
            if not engine.state.estop_latched:
                try:
                    engine.stop().result(ANSWER_S)
                except FutureTimeout:
                    engine.force_torque_off(f"end of run: the engine thread did not answer within {ANSWER_S:g} s")
                engine.wait_until(lambda s: s.mode == "hold" or s.estop_latched, 10.0)
        except KeyboardInterrupt as exc:
            interrupted = True
            if engine.emergency_stop_sync(getattr(exc, "reason", "Ctrl-C")) != "engine":
                messages.append("the engine thread did not answer the emergency stop: torque off was sent "
                                "through the emergency path")
        _finish(engine, before_rest, messages, shutdown_timeout)
    stuck = engine.stuck_on_shutdown
    if stuck:
        messages.append("the engine thread did not stop; the servos were torqued off through the emergency path:")
        messages += [f"  {line}" for line in engine.emergency_log]
    for m in messages:
        print(m, file=sys.stderr, flush=True)
    return EngineRunResult(engine.state, interrupted, stuck, messages)


def _finish(engine, before_rest: Callable[[], None], messages: list[str], shutdown_timeout: float) -> None:
    """Wait out a category-1 hold, then shut down; a Ctrl-C meanwhile torques off at once."""
    try:
        before_rest()
        if engine.state.estop_latched and engine.running:
            engine.wait_stopped(engine.safety.config.torque_off_delay_s + 1.0)
    except KeyboardInterrupt:
        engine.force_torque_off("Ctrl-C during the stop")
        messages.append("Ctrl-C during the stop: torque switched off at once")
    finally:
        while True:
            try:
                engine.shutdown(shutdown_timeout)
                break
            except KeyboardInterrupt:     # never leave with the engine half shut down
                engine.force_torque_off("Ctrl-C while shutting down")


class StopSignal(KeyboardInterrupt):
    """SIGTERM or SIGHUP, handled as Ctrl-C; ``reason`` names it for the e-stop."""

    def __init__(self, signum: int) -> None:
        name = signal.Signals(signum).name
        why = {"SIGHUP": "the terminal or session closed", "SIGTERM": "the process was asked to end"}.get(name, "")
        self.reason = f"{name} ({why})" if why else name
        super().__init__(self.reason)


def _raise_interrupt(signum, frame):
    raise StopSignal(signum)


@contextmanager
def stop_signals_as_interrupt() -> Iterator[None]:
    """SIGTERM and SIGHUP end what runs like Ctrl-C (an e-stop where an engine runs).

    Their default action kills the process at once, with the servos holding their last
    goals under torque: SIGTERM is how ``kill`` and service managers stop a program, and
    SIGHUP is what a closed terminal or a dropped SSH session sends. A SIGHUP that is
    ignored when the command starts (``nohup``: the user asked to survive a hangup) stays
    ignored. Only the main thread can set handlers; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if sig == signal.SIGHUP and signal.getsignal(sig) is signal.SIG_IGN:
            continue
        old[sig] = signal.signal(sig, _raise_interrupt)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def print_summary(engine, state) -> None:
    """The end-of-run report: timing, safety counters, the e-stop and every fault."""
    stats = engine.final_stats()
    print("summary: " + stats.summary())
    print(f"  real-time scheduling: {state.realtime}; engine watchdog: {state.engine_watchdog}")
    print(f"  safety: {state.counters['limit_clips']} limit clips, {state.counters['velocity_clamps']} "
          f"velocity clamps, {state.counters['nan_holds']} NaN holds")
    if state.estop_latched:
        print(f"  EMERGENCY STOP: {state.estop_reason}")
    for f in state.fault_log:
        print(f"  fault at t={f.t:.2f}s: {f}" + ("" if f.fatal else " (not fatal)"))
    if not state.fault_log:
        print("  no faults")
    sys.stdout.flush()
