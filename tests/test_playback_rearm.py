"""Motion (re)starts from where the REAL robot is, and no step above the velocity limit reaches any sink.

Issue 15, item 2: after an e-stop with torque off, re-arm started from the MuJoCo
preview's sagged pose and drove the real servos there in one frame. Here the
engine runs on a simulated clock (``start_stepped``/``tick_once``: the real
engine code, no thread) against sink doubles that model their actuator: a servo
that holds wherever it was left (or was pushed) while limp, and a preview that
sags. Every pose an actuator is asked for must be within one tick's velocity
limit of where that actuator is, on every path hypothesis can find.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from core.playback.engine import PlaybackEngine
from core.playback.safety import SafetyConfig
from core.playback.sink import SinkStatus
from core.playback.targets import LiveTargets
from core.robot import load_profile
from tests.test_playback_sinks import SinePlayer

PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)
RATE = 100.0
DT = 1.0 / RATE
MAX_STEP = PROFILE.max_speed_dps * DT
LO, HI = PROFILE.min_deg, PROFILE.max_deg
EPS = 1e-9


def outside(pose: np.ndarray) -> np.ndarray:
    """How far each joint is outside its limits (0 inside), degrees."""
    return np.maximum(LO - pose, pose - HI).clip(0)


class Actuator:
    """Shared bookkeeping: every write is checked against where the actuator is."""

    def __init__(self, name: str, pose: np.ndarray):
        self.name = name
        self.position = np.array(pose, dtype=float)     # where the actuator physically is
        self.torque = False
        self.connected = False
        self.violations: list[str] = []
        self.writes = 0

    def check(self, targets: np.ndarray, why: str) -> None:
        targets = np.asarray(targets, dtype=float)
        step = np.abs(targets - self.position)
        if np.any(step > MAX_STEP + EPS):
            j = int(np.argmax(step))
            self.violations.append(f"{self.name} {why}: {PROFILE.joint_names[j]} asked to move "
                                   f"{step[j]:.2f} deg in one tick (limit {MAX_STEP[j]:.2f})")
        # Limits hold: a target is inside them, or (the robot was found outside them) no
        # further out than where the actuator is, on the way back in.
        if np.any(outside(targets) > outside(self.position) + EPS) or not np.all(np.isfinite(targets)):
            self.violations.append(f"{self.name} {why}: target further outside the limits, or not finite")

    def open(self) -> None:
        self.connected = True

    def close(self) -> None:
        self.torque = False

    def status(self) -> SinkStatus:
        return SinkStatus(self.connected, self.torque, self.position.copy(), [])


class ServoDouble(Actuator):
    """A real servo bus: follows each goal while torque is on, stays put (or is pushed) while limp.

    Like DynamixelSink: torque comes on with the first write after open/re-enable.
    """

    simulated = False

    def __init__(self, name: str, pose: np.ndarray):
        super().__init__(name, pose)
        self._needs_on = True

    def write(self, targets, t) -> None:
        self.check(targets, "write" if self.torque else "first goal with torque on")
        if self._needs_on:
            self.torque, self._needs_on = True, False
        self.position = np.array(targets, dtype=float)
        self.writes += 1

    def torque_off(self) -> None:
        self.torque, self._needs_on = False, False

    def emergency_torque_off(self) -> None:
        self.torque_off()

    def re_enable_torque(self) -> None:
        self._needs_on = True

    def push(self, pose: np.ndarray) -> None:
        if not self.torque:
            self.position = np.clip(np.array(pose, dtype=float), LO, HI)


class PreviewDouble(Actuator):
    """The MuJoCo preview: sags toward its hanging pose while limp; follows the real robot when told."""

    simulated = True

    def __init__(self, name: str, pose: np.ndarray, hang: np.ndarray):
        super().__init__(name, pose)
        self.hang = np.clip(hang, LO, HI)
        self.follows = 0

    def open(self) -> None:
        super().open()
        self.torque = True

    def write(self, targets, t) -> None:
        self.check(targets, "write")
        self.position = np.array(targets, dtype=float)
        self.writes += 1

    def status(self) -> SinkStatus:
        if not self.torque:        # limp: the arms drop (fast: 5 degrees per status poll)
            self.position += np.clip(self.hang - self.position, -5.0, 5.0)
        return super().status()

    def torque_off(self) -> None:
        self.torque = False

    def torque_on(self) -> None:
        self.torque = True           # holding where it is (MujocoSink.torque_on)

    def follow_pose(self, pose) -> None:
        pose = np.asarray(pose, dtype=float)
        self.position = np.where(np.isfinite(pose), pose, self.position)
        self.follows += 1


class SimClock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


poses = st.lists(st.floats(-150.0, 150.0), min_size=N, max_size=N).map(np.array)
actions = st.one_of(
    st.tuples(st.just("play"), poses, st.floats(0.0, 40.0), st.booleans()),
    st.tuples(st.just("stop")),
    st.tuples(st.just("hold")),
    st.tuples(st.just("estop")),
    st.tuples(st.just("rearm")),
    st.tuples(st.just("mirror"), poses),
    st.tuples(st.just("live"), poses),
    st.tuples(st.just("silence")),
    st.tuples(st.just("push"), poses),
    st.tuples(st.just("tempo"), st.floats(0.2, 3.0)),
    st.tuples(st.just("ticks"), st.integers(1, 60)),
)


def run_sequence(seq, category: int, start_servo: np.ndarray, start_preview: np.ndarray,
                 hang: np.ndarray) -> tuple[ServoDouble, PreviewDouble]:
    clock = SimClock()
    servo = ServoDouble("servos", start_servo)
    preview = PreviewDouble("preview", start_preview, hang)
    cfg = SafetyConfig(stop_ramp_s=0.05, torque_off_delay_s=0.2, watchdog_ease_after_s=0.3)
    # Preview first, as the app orders its sinks: the order must not matter.
    eng = PlaybackEngine(PROFILE, [preview, servo], rate_hz=RATE, estop_category=category, safety=cfg,
                         watchdog_s=0.1, blend_s=0.3, realtime=False, engine_watchdog=None, clock=clock)
    eng.start_stepped()
    live = LiveTargets(N)
    feeding = None

    def tick(n: int) -> None:
        for _ in range(n):
            clock.t += DT
            if feeding is not None:
                live.put(feeding, timestamp=clock.t)
            eng.tick_once()

    for action in seq:
        kind = action[0]
        if kind == "play":
            _, centre, amp, loop = action
            eng.play(SinePlayer(np.clip(centre, LO, HI), amp=amp, freq=0.7), loop=loop)
        elif kind == "stop":
            eng.stop()
        elif kind == "hold":
            eng.hold()
        elif kind == "estop":
            eng.emergency_stop("test")
        elif kind == "rearm":
            eng.rearm()
        elif kind == "mirror":
            feeding = action[1]
            eng.mirror(live)
        elif kind == "live":
            feeding = action[1]
        elif kind == "silence":
            feeding = None                # the watchdog holds, then eases to rest
        elif kind == "push":
            servo.push(action[1])
        elif kind == "tempo":
            eng.set_tempo(action[1])
        tick(action[1] if kind == "ticks" else 2)
    tick(5)
    eng.shutdown()
    return servo, preview


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seq=st.lists(actions, min_size=1, max_size=25), category=st.sampled_from([0, 1]),
       start_servo=poses, start_preview=poses, hang=poses)
@example(  # the reported case: stop with torque off, the preview sags, the servos stay; re-arm; play
    seq=[("play", PROFILE.rest_deg + 40.0, 20.0, True), ("ticks", 50), ("estop",), ("ticks", 40),
         ("push", PROFILE.rest_deg + 25.0), ("ticks", 10), ("rearm",), ("ticks", 5),
         ("play", PROFILE.rest_deg, 10.0, True), ("ticks", 60)],
    category=0, start_servo=PROFILE.rest_deg + 10.0, start_preview=PROFILE.rest_deg, hang=PROFILE.rest_deg - 60.0)
def test_no_step_above_the_velocity_limit_reaches_any_actuator(seq, category, start_servo, start_preview, hang):
    servo, preview = run_sequence(seq, category, start_servo, start_preview, hang)
    assert servo.violations == [] and preview.violations == []


def test_start_and_rearm_go_from_the_real_servos_pose_and_the_preview_follows():
    """The issue's case, spelled out: preview sagged, servos somewhere else, re-arm, play."""
    hang = np.clip(PROFILE.rest_deg - 60.0, LO, HI)
    seq = [("play", PROFILE.rest_deg + 40.0, 0.0, True), ("ticks", 200), ("estop",), ("ticks", 60),
           ("push", PROFILE.rest_deg + 25.0), ("ticks", 10)]
    clock = SimClock()
    servo = ServoDouble("servos", np.clip(PROFILE.rest_deg + 10.0, LO, HI))
    preview = PreviewDouble("preview", PROFILE.rest_deg, hang)
    eng = PlaybackEngine(PROFILE, [preview, servo], rate_hz=RATE, estop_category=0, realtime=False,
                         engine_watchdog=None, clock=clock).start_stepped()
    # Start: from the servos' pose, and the preview is put there.
    assert np.allclose(eng.state.commanded_deg, servo.position)
    assert np.allclose(preview.position, servo.position) and preview.follows == 1
    for kind, *args in seq:
        if kind == "play":
            eng.play(SinePlayer(np.clip(args[0], LO, HI), amp=args[1]))
        elif kind == "estop":
            eng.emergency_stop("test")
        elif kind == "push":
            servo.push(args[0])
        for _ in range(args[0] if kind == "ticks" else 1):
            eng.tick_once()
    pushed = servo.position.copy()
    # While limp the preview shows where the real robot is; on its own it would have sagged to `hang`.
    assert np.allclose(preview.position, pushed) and np.abs(hang - pushed).max() > 20.0
    fut = eng.rearm()
    eng.tick_once()
    fut.result(0)
    assert np.allclose(eng.state.commanded_deg, pushed, atol=MAX_STEP.max())
    assert np.abs(preview.position - pushed).max() <= MAX_STEP.max() + EPS   # the preview follows the robot
    for _ in range(20):
        eng.tick_once()
    assert servo.violations == [] and preview.violations == []
    eng.shutdown()


@pytest.mark.parametrize("where", ["start", "rearm"])
def test_real_servos_and_real_preview_on_the_bus(where):
    """The same with the real objects: MuJoCo physics sagging, the emulated servos pushed elsewhere."""
    mujoco_sink = pytest.importorskip("core.io.mujoco_sink")
    from core.io.dynamixel.emulator import ServoEmulator
    from core.io.dynamixel.sink import sink_for_port
    from tests.test_playback_engine import wave

    roll = PROFILE.joint_names.index("r_shoulder_roll")
    elbow = PROFILE.joint_names.index("r_elbow")
    pose = PROFILE.rest_deg.copy()
    pose[roll], pose[elbow] = 35.0, 50.0          # where a hand left the limp arm
    goal_addr = 30
    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, return_delay_us=0, realtime=True) as emu:
        def push_servos():
            for k, sid in enumerate(PROFILE.servo_ids):
                emu.move_by_hand(sid, int(PROFILE.degrees_to_positions(pose)[k]))

        if where == "start":
            push_servos()
        preview = mujoco_sink.MujocoSink(PROFILE)
        servos = sink_for_port(emu.device_path, PROFILE, latency_ms=25.0, tick_budget_s=0.035)
        eng = PlaybackEngine(PROFILE, [preview, servos], estop_category=0).start()
        try:
            if where == "rearm":
                eng.play(wave()).result(10)
                assert eng.wait_until(lambda s: s.commanded_deg[roll] > 40.0, 30)
                eng.emergency_stop("test").result(10)
                push_servos()                # limp: a hand moves the real arm somewhere else
                # The preview shows the real arm (on its own it would sag under gravity).
                assert eng.wait_until(lambda s: abs(dict(s.sinks)["mujoco"].measured_deg[roll] - 35.0) < 3.0, 30)
                since = emu.packets()[-1].time
                eng.rearm().result(10)
            else:
                since = float("-inf")
            first = emu.wait_for_packet(lambda p: p.instruction == 0x83 and p.params[0] == goal_addr,
                                        timeout=10, since=since)
            assert first is not None
            raw = np.array([first.params[3 + 3 * k] | (first.params[4 + 3 * k] << 8) for k in range(N)])
            goals = PROFILE.positions_to_degrees(raw)
            resolution = 300.0 / 1023
            assert np.all(np.abs(goals - pose) <= MAX_STEP + 2 * resolution), (goals - pose).round(1)
            # the preview follows (its position servos droop a few degrees under gravity)
            assert eng.wait_until(lambda s: abs(dict(s.sinks)["mujoco"].measured_deg[roll] - 35.0) < 10.0
                                  and abs(dict(s.sinks)["mujoco"].measured_deg[elbow] - 50.0) < 10.0, 10)
        finally:
            eng.shutdown()
