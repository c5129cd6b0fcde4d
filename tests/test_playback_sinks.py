"""Sink protocol conformance of the real sinks, and the test doubles the other playback tests share."""

from __future__ import annotations

import threading

import numpy as np

from core.errors import ServoBusError
from core.playback.sink import Alarm, SinkStatus


class RecordingSink:
    """A sink that records every call (in order) and can be told to fail."""

    def __init__(self, name: str, n_joints: int, measured: np.ndarray | None = None):
        self.name = name
        self.n = n_joints
        self.events: list[tuple[str, object]] = []   # ("write", pose) / ("torque_off", None) / ...
        self.lock = threading.Lock()
        self.torque = False
        self.connected = False
        self.alarms: list[Alarm] = []
        self.measured = None if measured is None else np.array(measured, dtype=float)
        self.fail_writes = False
        self.fail_after: int | None = None          # raise on the write after this many

    def open(self) -> None:
        self.connected = True
        self.torque = True
        self._log("open", None)

    def write(self, targets_deg: np.ndarray, t: float) -> None:
        n_writes = len(self.writes())
        if self.fail_writes or (self.fail_after is not None and n_writes >= self.fail_after):
            self.connected = False
            raise ServoBusError(f"{self.name}: port lost (test)")
        self._log("write", np.array(targets_deg, dtype=float))
        if self.measured is not None:
            self.measured = np.array(targets_deg, dtype=float)

    def torque_off(self) -> None:
        self.torque = False
        self._log("torque_off", None)

    def torque_on(self) -> None:
        self.torque = True
        self._log("torque_on", None)

    def status(self) -> SinkStatus:
        return SinkStatus(self.connected, self.torque,
                          None if self.measured is None else self.measured.copy(), list(self.alarms))

    def close(self) -> None:
        self.torque = False
        self._log("close", None)

    def _log(self, kind: str, payload: object) -> None:
        with self.lock:
            self.events.append((kind, payload))

    def writes(self) -> list[np.ndarray]:
        with self.lock:
            return [p for k, p in self.events if k == "write"]

    def count(self, kind: str) -> int:
        with self.lock:
            return sum(1 for k, _ in self.events if k == kind)

    def index_of(self, kind: str) -> int:
        """Position of the first ``kind`` event in the call sequence (-1 if none)."""
        with self.lock:
            for i, (k, _) in enumerate(self.events):
                if k == kind:
                    return i
        return -1


class SinePlayer:
    """A fake motion player: ``centre + amp * sin(2 pi f t)`` on every joint, degrees."""

    def __init__(self, centre: np.ndarray, amp: float = 20.0, freq: float = 0.5, duration: float | None = None):
        self.centre = np.array(centre, dtype=float)
        self.amp = amp
        self.freq = freq
        self.duration = duration
        self.time = 0.0
        self.amplitude = 1.0
        self.tempo = 1.0
        self.offset = 0.0

    def step(self, dt: float) -> np.ndarray:
        self.time += dt * self.tempo
        return self.centre + self.offset + self.amplitude * self.amp * np.sin(2 * np.pi * self.freq * self.time)

    @property
    def finished(self) -> bool:
        return self.duration is not None and self.time >= self.duration

    def set_amplitude(self, k: float) -> None:
        self.amplitude = k

    def set_tempo(self, k: float) -> None:
        self.tempo = k

    def set_offset(self, deg: float) -> None:
        self.offset = deg


# --- conformance ---------------------------------------------------------------------

def test_the_real_sinks_and_the_double_implement_the_sink_protocol():
    import pytest

    from core.playback.sink import Sink
    from core.robot import load_profile

    profile = load_profile("bioloid")
    assert isinstance(RecordingSink("rec", len(profile.joints)), Sink)
    mujoco_sink = pytest.importorskip("core.io.mujoco_sink")
    dxl_sink = pytest.importorskip("core.io.dynamixel.sink")
    preview = mujoco_sink.MujocoSink(profile)
    servos = dxl_sink.DynamixelSink("/dev/null-not-opened", profile)
    for sink in (preview, servos):
        assert isinstance(sink, Sink), type(sink).__name__
        # Re-arm needs a way to switch torque back on (optional in the protocol).
        assert hasattr(sink, "torque_on") or hasattr(sink, "re_enable_torque")
    # Before open() the status is cheap and says "not connected" (no I/O, no exception).
    assert preview.status().connected is False and servos.status().connected is False


def test_the_recording_double_fails_as_told():
    import pytest

    from core.errors import ServoBusError

    sink = RecordingSink("rec", 3)
    sink.open()
    sink.fail_after = 1
    sink.write(np.zeros(3), 0.0)
    with pytest.raises(ServoBusError, match="port lost"):
        sink.write(np.zeros(3), 0.01)
    assert sink.status().connected is False and sink.count("write") == 1
