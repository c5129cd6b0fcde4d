"""The MuJoCo preview as a playback sink (``--sink mujoco``).

Each :meth:`MujocoSink.write` sets the targets and steps the physics by the
engine time elapsed since the previous write, so the simulated robot runs in
lockstep with the playback engine. :meth:`MujocoSink.torque_off` makes the
model limp, as the real servos go: under gravity, with the torso fixed, the
arms drop, so an emergency stop is visible in the preview.

After a torque-off the safety layer stops writing; the limp robot then
free-runs on the wall clock, advanced whenever :meth:`status` (polled by the
engine each tick) or :meth:`render` (the GUI) is called.

The sink is ``simulated``: when real servos are connected too, its sagged
pose never decides where motion (re)starts; the engine puts it at the real
robot's pose instead (:meth:`MujocoSink.follow_pose`), so the preview follows
the robot.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from core.io.mujoco_preview import MujocoPreview
from core.playback.sink import Alarm, SinkStatus
from core.robot import RobotProfile

#: Longest wall-clock gap (s) simulated in one go while limp (a paused GUI must
#: not cause a burst of catch-up physics).
MAX_FREE_RUN_S = 0.1
#: Most engine time (s) one write simulates: after the engine thread was held up, the
#: preview skips ahead instead of catching up (0.5 s of physics is ~12 ms of CPU in the
#: engine's tick, which must stay short: see core/playback/watchdog.py).
MAX_WRITE_STEP_S = 0.05


class MujocoSink:
    """Playback sink driving a :class:`MujocoPreview`.

    Parameters
    ----------
    profile : RobotProfile or str
        Robot profile (or its built-in name / path).
    preview : MujocoPreview, optional
        Use this preview (the caller keeps ownership); otherwise one is made
        by :meth:`open` with ``width``, ``height``, ``physics``, ``camera``
        (None: the model's ``front_side`` camera if it has one, else MuJoCo's
        free camera aimed at the robot; see :class:`MujocoPreview`).
    name : str
        Sink name the engine reports faults under.
    """

    simulated = True

    def __init__(self, profile: RobotProfile | str = "bioloid", preview: MujocoPreview | None = None,
                 width: int = 320, height: int = 240, physics: bool = True, camera: str | None = None,
                 name: str = "mujoco", mjcf_path: str | Path | None = None):
        self.name = name
        self._profile = profile
        self._options = dict(width=width, height=height, physics=physics, camera=camera, mjcf_path=mjcf_path)
        self._preview = preview
        self._owns_preview = preview is None
        self._last_t: float | None = None
        self._last_wall: float | None = None
        self._writes = 0
        self._alarms: list[Alarm] = []
        self._free_run_lock = threading.Lock()  # status() (engine) and render() (GUI) both advance

    @property
    def preview(self) -> MujocoPreview:
        """The preview (opened on first use)."""
        if self._preview is None:
            self.open()
        assert self._preview is not None
        return self._preview

    def open(self) -> None:
        """Load the model (if not given one) and switch the torque on; idempotent."""
        if self._preview is None:
            self._preview = MujocoPreview(self._profile, **self._options)
            self._owns_preview = True
        if not self._preview.torque_enabled:
            self._preview.torque_on()
        self._last_t = None
        self._last_wall = time.monotonic()

    def write(self, targets_deg: np.ndarray, t: float) -> None:
        """Set the targets (n_joints,) degrees and simulate up to engine time ``t`` (s).

        The first write after :meth:`open` only sets targets; a ``t`` earlier
        than the previous one (engine restarted) also simulates nothing.
        """
        preview = self.preview
        preview.set_targets(targets_deg)
        dt = 0.0 if self._last_t is None else min(max(0.0, float(t) - self._last_t), MAX_WRITE_STEP_S)
        self._last_t = float(t)
        preview.step(dt)
        self._last_wall = time.monotonic()
        self._writes += 1

    def follow_pose(self, pose_deg: np.ndarray) -> None:
        """Show the real robot's pose (n_joints,) degrees: the model is put there, still (NaN: unchanged)."""
        with self._free_run_lock:
            self.preview.place(pose_deg)
            self._last_wall = time.monotonic()

    def torque_on(self) -> None:
        """Actuators back on, holding the pose the robot has now (used on re-arm)."""
        self.preview.torque_on()

    def torque_off(self) -> None:
        """Zero the actuator gains at once (stop category 0)."""
        self._free_run()
        self.preview.torque_off()
        self._last_wall = time.monotonic()

    def _free_run(self) -> None:
        # While limp nobody writes, so the fall is advanced by the wall clock.
        if self._preview is None or self._preview.torque_enabled:
            return
        with self._free_run_lock:
            now = time.monotonic()
            if self._last_wall is not None:
                self._preview.step(min(now - self._last_wall, MAX_FREE_RUN_S))
            self._last_wall = now

    def status(self) -> SinkStatus:
        """Measured angles (n_joints,) degrees and torque state; no alarms in simulation."""
        if self._preview is None:
            return SinkStatus(connected=False, torque_on=False, alarms=list(self._alarms))
        self._free_run()
        p = self._preview
        return SinkStatus(
            connected=True, torque_on=p.torque_enabled, measured_deg=p.joint_positions_deg(),
            alarms=list(self._alarms),
            detail={"sim_time_s": p.sim_time, "writes": self._writes, "physics": p.physics},
        )

    def render(self) -> np.ndarray:
        """A frame of the current pose, shape (height, width, 3) uint8 RGB."""
        self._free_run()
        return self.preview.render()

    def close(self) -> None:
        """Release the preview if this sink made it; safe to call twice."""
        if self._preview is not None and self._owns_preview:
            self._preview.close()
            self._preview = None
