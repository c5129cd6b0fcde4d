"""Immutable snapshots of the playback engine, readable from any thread without a lock."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.playback.loop import TickStats
from core.playback.safety import Fault
from core.playback.sink import SinkStatus


class Mode:
    """What the engine is doing (plain strings, JSON-safe)."""

    IDLE = "idle"            # not started, or shut down
    HOLD = "hold"            # holding a pose
    PLAY = "play"            # a learned motion is stepping
    MIRROR = "mirror"        # following live targets
    STOPPING = "stopping"    # easing to the rest pose
    ESTOP = "estop"          # emergency stop latched: nothing moves until rearm


@dataclass(frozen=True)
class EngineState:
    """One snapshot of the engine; replaced (never mutated) every tick.

    Attributes
    ----------
    mode : str
        One of :class:`Mode`.
    t : float
        Engine time (s) of the tick this snapshot was taken at.
    running : bool
        The engine thread is alive.
    estop_latched : bool
    estop_reason : str or None
        Why the stop latched (the first reason), e.g. ``"user: Ctrl-C"`` or
        ``"dynamixel:/dev/pts/3: write_error: port closed"``.
    estop_category : int
        0: torque off at once; 1: controlled stop, hold, then torque off.
    stop_phase : str
        ``none``, ``ramp``, ``hold`` or ``torque_off``.
    faults : tuple of Fault
        Faults active since the last successful re-arm.
    fault_log : tuple of Fault
        The most recent faults, cleared or not.
    commanded_deg : ndarray, shape (n_joints,)
        What the safety layer sent to the sinks this tick (read-only).
    desired_deg : ndarray, shape (n_joints,)
        What the source (after blending) asked for (read-only; NaN = hold).
    watchdog : str
        ``off`` (not mirroring), ``ok``, ``hold`` or ``easing``.
    target_age_s : float or None
        Age of the newest live targets (mirror mode).
    blending : bool
        A smooth hand-over to a new source is in progress.
    motion : str or None
        Name of the motion playing.
    loop : bool
    motion_time : float or None
        The player's own time (s), if it has one.
    section : str or None
        The playing motion's section: ``intro``, ``loop``, ``outro``, ``return`` or ``end``.
    holding : bool
        Its loop is being held (sustain).
    amplitude, tempo : float
    offset_deg : float or ndarray
    tick_stats : TickStats
    sinks : tuple of (str, SinkStatus or None)
        Latest status of each sink, in the order given to the engine.
    counters : dict
        ``limit_clips``, ``velocity_clamps``, ``nan_holds``, ``writes_failed``,
        ``watchdog_trips``, ``source_errors``, ``listener_errors``,
        ``estop_latency_s``, ``source_interrupts``.
    realtime : str
        The loop thread's scheduling: ``granted (SCHED_FIFO priority 10)``,
        ``refused (<why>)`` or ``off (not requested)``.
    engine_watchdog : str
        ``off`` or ``on (trips N, source interrupts M ...)``: the thread that
        torques off when the engine thread is stuck.
    """

    mode: str
    t: float
    running: bool
    estop_latched: bool
    estop_reason: str | None
    estop_category: int
    stop_phase: str
    faults: tuple[Fault, ...]
    fault_log: tuple[Fault, ...]
    commanded_deg: np.ndarray
    desired_deg: np.ndarray
    watchdog: str
    target_age_s: float | None
    blending: bool
    motion: str | None
    loop: bool
    motion_time: float | None
    section: str | None
    holding: bool
    amplitude: float
    tempo: float
    offset_deg: float | np.ndarray
    tick_stats: TickStats
    sinks: tuple[tuple[str, SinkStatus | None], ...]
    counters: dict
    realtime: str = "off (not requested)"
    engine_watchdog: str = "off"

    @property
    def player_lost(self) -> str:
        """What the watchdog does while the live player is lost ("" when it does nothing), for an operator."""
        return {"hold": "PLAYER LOST: holding the pose", "easing": "PLAYER LOST: easing to rest"}.get(self.watchdog, "")

    def summary(self) -> str:
        """One status line for a terminal."""
        s = self.tick_stats
        parts = [f"t={self.t:7.2f}s", f"mode={self.mode}"]
        if self.motion:
            parts.append(f"motion={self.motion}")
            if self.section:
                parts.append(f"section={self.section}{' (held)' if self.holding else ''}")
        parts.append(f"jitter p50/p99 {s.jitter_p50_ms:.2f}/{s.jitter_p99_ms:.2f} ms")
        parts.append(f"overruns {s.overruns}")
        if self.watchdog not in ("off", "ok"):
            parts.append(f"watchdog={self.watchdog}")
        if self.estop_latched:
            parts.append(f"ESTOP ({self.stop_phase}): {self.estop_reason}")
        if self.faults:
            parts.append(f"{len(self.faults)} fault(s)")
        return "  ".join(parts)


def frozen_copy(a: np.ndarray) -> np.ndarray:
    """A read-only copy, so a snapshot can be shared between threads."""
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out
