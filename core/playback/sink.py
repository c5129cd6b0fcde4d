"""The interface every output (MuJoCo preview, servo bus) implements.

The playback engine calls a sink from its own real-time thread only; a sink is
never shared between threads (the servo port has exactly one owner). The one
exception is the optional ``emergency_torque_off()``, which the engine
watchdog (and the exit path of a command whose engine thread is stuck) calls
from another thread: a sink that offers it makes it thread-safe.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Alarm:
    """A fault a sink reports (servo alarm, lost servo, lost port)."""

    source: str          # e.g. "servo 3", "port /dev/pts/4", "mujoco"
    kind: str            # "overheat", "overload", "voltage", "silent", "port_lost", ...
    message: str
    fatal: bool = True   # fatal alarms make the safety layer stop motion


@dataclass
class SinkStatus:
    """Latest state a sink knows; cheap to read (no I/O)."""

    connected: bool
    torque_on: bool
    measured_deg: np.ndarray | None = None          # shape (n_joints,), NaN for unknown
    alarms: list[Alarm] = field(default_factory=list)
    detail: dict = field(default_factory=dict)      # per-servo readings etc., JSON-safe


@runtime_checkable
class Sink(Protocol):
    """An output for joint targets in robot-profile joint order (degrees).

    ``write`` gets targets already checked by the safety layer. It raises
    :class:`core.errors.ServoBusError` (or another :class:`core.errors.UPGError`)
    when the output fails; the engine then stops safely and reports why.

    Optional (not part of the protocol, looked up with ``getattr``):

    - ``simulated`` (bool attribute, default False): the sink is a simulation
      (the MuJoCo preview). Its measured pose never decides where motion
      starts while a real sink reports one; it is made to follow the real
      robot's pose instead (``follow_pose``).
    - ``follow_pose(pose_deg)``: a simulated sink puts its model at the real
      robot's pose (no dynamics, torque state unchanged).
    - ``refresh_status(progress=None)``: read every actuator now (before a
      re-arm decides where motion restarts from); engine thread only;
      ``progress()`` is called between actuators (the engine's heartbeat).
    - ``torque_on()`` switches the actuators back on at once, holding where
      they are; ``re_enable_torque()`` switches them on with the next
      ``write``. Called on re-arm; a sink with neither gets no call.
    - ``emergency_torque_off()``: torque off that is safe to call from ANY
      thread while the engine thread is stuck (the engine watchdog's path);
      afterwards ``write`` sends no goals until re-armed.
    - ``idle(t)``: called each tick while torque is off after a stop (no
      targets are sent); a servo sink uses it to keep reading status.
    """

    name: str

    def open(self) -> None: ...

    def write(self, targets_deg: np.ndarray, t: float) -> None:
        """Send one tick of targets, shape (n_joints,), at engine time ``t`` (s)."""
        ...

    def torque_off(self) -> None:
        """Release every actuator at once (stop category 0)."""
        ...

    def status(self) -> SinkStatus: ...

    def close(self) -> None:
        """Torque off (hardware) and release resources; safe to call twice."""
        ...
