"""A motion played offline through the product's own path: engine, player and safety layer, no hardware.

``bench continue`` judges what the robot is commanded when the operator holds a
motion (``play --sustain``, the control room's Hold): the engine builds its player
as it does for ``play`` (:func:`core.playback.engine.default_player_factory`: the
robot's joint order, rest pose and speed limits), blends into it from the robot's
rest pose, and every target passes the one safety layer (joint and velocity
limits) before the sink. Here the engine runs in stepped mode (a simulated clock,
no thread, no watchdog) and its sink records what it was given.
"""

from __future__ import annotations

import numpy as np

from core.playback.sink import SinkStatus
from core.robot import RobotProfile


class _RecordingSink:
    """Keeps every tick's targets (degrees, profile joint order) and engine time."""

    name = "offline"
    simulated = True

    def __init__(self) -> None:
        self.times: list[float] = []
        self.targets: list[np.ndarray] = []

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def torque_off(self) -> None:
        pass

    def status(self) -> SinkStatus:
        return SinkStatus(True, True, None, [])

    def write(self, targets_deg: np.ndarray, t: float) -> None:
        self.times.append(float(t))
        self.targets.append(np.array(targets_deg, dtype=np.float64))


def commanded_path(motion, profile: RobotProfile, times: np.ndarray, rate_hz: float = 100.0,
                   hold: bool = True) -> np.ndarray:
    """The targets the safety layer passes while ``motion`` plays, at motion times ``times``.

    Parameters
    ----------
    motion : LearnedMotion
    profile : RobotProfile
        The robot it plays on (its joints must include the motion's).
    times : ndarray, shape (n,)
        Motion times (s, from the start of the play), increasing.
    rate_hz : float
        The engine's tick rate (``play``'s default, 100 Hz).
    hold : bool
        Hold the loop as ``play --sustain`` does (True), or play once and hold the last pose.

    Returns
    -------
    ndarray, shape (n, n_motion_joints)
        Columns in ``motion.joint_names`` order, linearly interpolated between ticks.
    """
    from core.playback.engine import PlaybackEngine

    times = np.asarray(times, dtype=np.float64)
    sink = _RecordingSink()
    engine = PlaybackEngine(profile, [sink], rate_hz=rate_hz, realtime=False, engine_watchdog=None)
    engine.start_stepped()
    try:
        if hold:
            engine.hold_loop(True)
        engine.play(motion, loop=False, name="offline")
        engine.tick_once()                 # carries the play out, and writes the player's first step:
        start = sink.times[-1] - 1.0 / rate_hz   # motion time 1 / rate_hz
        ticks = int(np.ceil((times[-1] if times.size else 0.0) * rate_hz)) + 1
        for _ in range(ticks):
            engine.tick_once()
    finally:
        engine.shutdown()
    t = np.asarray(sink.times) - start
    out = np.vstack(sink.targets)
    cols = [profile.joint_names.index(j) for j in motion.joint_names]
    return np.column_stack([np.interp(times, t, out[:, c]) for c in cols])


__all__ = ["commanded_path"]
