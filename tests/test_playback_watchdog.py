"""A control loop is never wedged by its source: bounded source work, the engine watchdog, the exit path.

Issue 15, item 3: a motion whose step never ends froze the engine thread, Ctrl-C's
stop queued behind it, and 18 servos stayed torqued after ``play`` exited with a
TimeoutError traceback. Checks here are on behaviour (what reached the bus, the
latch, the exit code), with generous timeouts; nothing is timed.
"""

from __future__ import annotations

import _thread
import gc
import threading
import time

import numpy as np
import pytest

from core.io.dynamixel.emulator import ServoEmulator
from core.io.dynamixel.sink import DynamixelSink
from core.playback.engine import PlaybackEngine
from core.playback.state import Mode
from core.playback.watchdog import WatchdogConfig
from core.robot import load_profile
from tests.test_playback_sinks import RecordingSink, SinePlayer

pytestmark = pytest.mark.timeout(120)

PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)
SYNC_WRITE = 0x83


class SpinningPlayer(SinePlayer):
    """A step that never ends, as a motion with ``duration = 1e-300`` does (10^298 schedule
    crossings per tick); it even catches ``Exception`` around its loop."""

    def __init__(self, centre, after_s: float = 0.2):
        super().__init__(centre, amp=5.0)
        self.after_s = after_s
        self.spins = 0

    def step(self, dt):
        if self.time < self.after_s:
            return super().step(dt)
        while True:
            try:
                self.spins += 1
            except Exception:          # noqa: BLE001 - a careless source cannot swallow the interrupt
                pass


class BlockedPlayer(SinePlayer):
    """A step that blocks in C (a lock wait): no bytecode runs, so no interrupt can land."""

    def __init__(self, centre, release: threading.Event, after_s: float = 0.2):
        super().__init__(centre, amp=5.0)
        self.after_s = after_s
        self.release = release
        self.blocked = threading.Event()

    def step(self, dt):
        if self.time >= self.after_s:
            self.blocked.set()
            self.release.wait()
        return super().step(dt)


class EmergencySink(RecordingSink):
    """A recording sink with the thread-safe emergency path; logs the calling thread."""

    def __init__(self, name, n):
        super().__init__(name, n)
        self.emergency_threads: list[str] = []

    def emergency_torque_off(self) -> None:
        self.emergency_threads.append(threading.current_thread().name)
        self.torque = False
        self._log("emergency_torque_off", None)


class SpinningSink(EmergencySink):
    """Its write spins forever once told to (a sink bug that burns the engine thread's CPU)."""

    def __init__(self, name, n):
        super().__init__(name, n)
        self.spin = threading.Event()
        self.released = threading.Event()

    def write(self, targets_deg, t):
        if self.spin.is_set():
            while not self.released.is_set():
                pass
            self.spin.clear()
        super().write(targets_deg, t)


@pytest.fixture
def emu():
    with ServoEmulator(protocol=1, ids=PROFILE.servo_ids, return_delay_us=0, realtime=True) as e:
        yield e


def servo_sink(emu) -> DynamixelSink:
    from core.io.dynamixel.sink import sink_for_port

    return sink_for_port(emu.device_path, PROFILE, latency_ms=25.0, tick_budget_s=0.035)


def test_a_source_step_that_never_ends_is_stopped_and_the_robot_holds(emu):
    servos = servo_sink(emu)
    eng = PlaybackEngine(PROFILE, [servos], estop_category=0).start()
    try:
        player = SpinningPlayer(PROFILE.rest_deg)
        eng.play(player, name="endless").result(10)
        assert eng.wait_until(lambda s: any(f.kind == "source_overrun" for f in s.faults), 30)
        state = eng.state
        assert player.spins > 0                     # it really was stuck in its step
        assert state.mode == Mode.HOLD and not state.estop_latched
        fault = next(f for f in state.faults if f.kind == "source_overrun")
        assert not fault.fatal and "ms of CPU" in fault.message and "holding" in fault.message
        assert state.counters["source_interrupts"] >= 1
        # The loop goes on: goals keep reaching the bus, the servos hold the pose.
        since = time.monotonic()
        assert emu.wait_for_packet(lambda p: p.instruction == SYNC_WRITE, timeout=10, since=since)
        assert all(emu.torque_states().values())
        eng.play(SinePlayer(PROFILE.rest_deg, amp=3.0)).result(10)    # and takes new commands
        assert eng.wait_until(lambda s: s.mode == Mode.PLAY, 10)
    finally:
        eng.shutdown()


class CollectingPlayer(SinePlayer):
    """A healthy step in which, once, a full garbage collection of a large heap runs (in a
    long-running app or test process it lands in whichever thread allocates at the time)."""

    def __init__(self, centre, heap_objects: int = 400_000, at_s: float = 0.2):
        super().__init__(centre, amp=5.0)
        self.heap = [[] for _ in range(heap_objects)]       # tracked containers the collector walks
        self.at_s = at_s
        self.collect_cpu_s: float | None = None

    def step(self, dt):
        if self.collect_cpu_s is None and self.time >= self.at_s:
            t0 = time.thread_time()
            gc.collect()
            self.collect_cpu_s = time.thread_time() - t0
        return super().step(dt)


def test_a_garbage_collection_inside_a_step_is_not_the_steps_overrun():
    """CI saw a looped show drop to a hold mid-suite: a collection in the step counted against it."""
    budget = 0.002
    sink = RecordingSink("rec", N)
    eng = PlaybackEngine(PROFILE, [sink], engine_watchdog=WatchdogConfig(source_cpu_s=budget)).start()
    try:
        player = CollectingPlayer(PROFILE.rest_deg)
        eng.play(player, name="collecting").result(10)
        assert eng.wait_until(lambda s: player.collect_cpu_s is not None and s.t > player.at_s + 0.3
                              or s.mode != Mode.PLAY, 60)
        state = eng.state
        assert player.collect_cpu_s is not None and player.collect_cpu_s > budget, player.collect_cpu_s
        assert [f.message for f in state.faults if f.kind == "source_overrun"] == []
        assert state.mode == Mode.PLAY and not state.estop_latched, (state.mode, state.estop_reason)
    finally:
        eng.shutdown()


def test_an_emergency_stop_the_stuck_engine_does_not_carry_out_is_carried_out_past_it(emu):
    # Stuck-tick thresholds far away: only the pending stop can trip the watchdog here.
    from core.playback.watchdog import WatchdogConfig

    servos = servo_sink(emu)
    stuck = SpinningSink("stuck-preview", N)
    eng = PlaybackEngine(PROFILE, [servos, stuck], estop_category=1,
                         engine_watchdog=WatchdogConfig(stall_s=600, stall_cpu_s=600, hang_s=600)).start()
    try:
        eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(10)
        assert eng.wait_until(lambda s: s.t > 0.3, 30)
        stuck.spin.set()
        time.sleep(0.3)                              # the engine thread is now inside the spinning write
        assert not eng.state.estop_latched
        eng.emergency_stop("operator")               # queued to the stuck thread ...
        assert eng.wait_until(lambda s: s.estop_latched, 30)
        assert "emergency stop (operator) was not carried out" in eng.state.estop_reason
        assert eng.wait_until(lambda s: not any(emu.torque_states().values()), 30)   # ... done past it
        assert stuck.emergency_threads == ["engine-watchdog"]
        stuck.released.set()
    finally:
        stuck.released.set()
        eng.shutdown()


def test_a_stuck_tick_is_torqued_off_from_the_watchdog_thread(emu):
    servos = servo_sink(emu)
    stuck = SpinningSink("stuck-preview", N)
    eng = PlaybackEngine(PROFILE, [servos, stuck], estop_category=1).start()
    try:
        eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(10)
        assert eng.wait_until(lambda s: s.t > 0.3, 30)
        assert all(emu.torque_states().values())
        since = time.monotonic()
        stuck.spin.set()                             # the engine thread now spins in a sink write
        assert eng.wait_until(lambda s: s.estop_latched, 30)
        state = eng.state
        assert state.estop_reason.startswith("engine watchdog: the engine thread is stuck")
        assert "stuck-preview" in state.estop_reason and state.stop_phase == "torque_off"
        # Torque went off on the bus while the engine thread was still stuck (category 1 would
        # otherwise hold for a second): the broadcast came from the watchdog thread.
        assert emu.wait_for_packet(lambda p: p.servo_id == 0xFE and p.instruction == 0x03
                                   and p.params[:2] == bytes([24, 0]), timeout=10, since=since)
        assert not any(emu.torque_states().values())
        assert stuck.emergency_threads == ["engine-watchdog"]
        assert stuck.spin.is_set() and not stuck.released.is_set()      # still stuck now
        # Released, the engine thread takes the latch over and writes no goal again.
        stuck.released.set()
        assert eng.wait_until(lambda s: s.mode == Mode.ESTOP and s.t > state.t + 0.3, 30)
        after = time.monotonic()
        t = eng.state.t
        assert eng.wait_until(lambda s: s.t > t + 0.3, 30)
        assert emu.packets(since=after, instruction=SYNC_WRITE) == []
        assert not any(emu.torque_states().values())
        assert eng.state.estop_reason.startswith("engine watchdog")
    finally:
        stuck.released.set()
        eng.shutdown()


def test_a_blocked_tick_trips_the_watchdog_too_and_play_exits_with_torque_off(emu, capsys):
    from core.cli._engine_run import drive_engine

    release = threading.Event()
    servos = servo_sink(emu)
    eng = PlaybackEngine(PROFILE, [servos], estop_category=1).start()
    try:
        eng.play(BlockedPlayer(PROFILE.rest_deg, release), name="blocked").result(10)
        result = drive_engine(eng, 60.0, 0, lambda st: "", shutdown_timeout=1.0)
        assert result.stuck and result.exit_code() == 1
        assert result.state.estop_latched and "not answering" in result.state.estop_reason
        assert not any(emu.torque_states().values())
        err = capsys.readouterr().err
        assert "did not stop" in err and "torque off sent" in err
    finally:
        release.set()
        eng.shutdown()


def test_ctrl_c_with_a_stuck_engine_ends_with_torque_off_and_no_traceback(emu, capsys):
    """Without the watchdog only the exit path is left: it must reach torque-off itself."""
    from core.cli._engine_run import drive_engine

    release = threading.Event()
    servos = servo_sink(emu)
    eng = PlaybackEngine(PROFILE, [servos], estop_category=1, engine_watchdog=None).start()
    try:
        player = BlockedPlayer(PROFILE.rest_deg, release)
        eng.play(player, name="blocked").result(10)
        assert player.blocked.wait(30)               # the engine thread is blocked in its step now
        assert all(emu.torque_states().values())
        timer = threading.Timer(0.2, _thread.interrupt_main)     # Ctrl-C
        timer.start()
        result = drive_engine(eng, None, 0, lambda st: "", shutdown_timeout=1.0)
        timer.join()
        assert result.interrupted and result.stuck and result.exit_code() == 130
        assert result.state.estop_latched and result.state.estop_reason.startswith("Ctrl-C")
        assert not any(emu.torque_states().values())
        assert "did not answer the emergency stop" in capsys.readouterr().err
    finally:
        release.set()
        eng.shutdown()


def test_a_motion_switch_that_takes_too_long_is_refused_and_holds(emu):
    """set_motion runs in the engine thread; a switch to a huge motion is bounded too."""
    from core.playback.commands import PlaybackError

    class SlowSwitchPlayer(SinePlayer):
        def set_motion(self, motion):
            while True:
                pass

    class FakeMotion:
        joint_names = ("r_elbow",)
        meta = {"name": "huge"}

    eng = PlaybackEngine(PROFILE, [RecordingSink("rec", N)],
                         player_factory=lambda m, p, loop: SlowSwitchPlayer(PROFILE.rest_deg),
                         engine_watchdog=WatchdogConfig(command_cpu_s=0.02)).start()
    try:
        eng.play(FakeMotion()).result(10)
        with pytest.raises(PlaybackError, match="switching to 'huge' took more than 20 ms"):
            eng.play(FakeMotion()).result(30)
        assert eng.state.mode == Mode.HOLD and not eng.state.estop_latched
        assert eng.wait_until(lambda s: s.t > 0.2, 10)
    finally:
        eng.shutdown()


def test_realtime_scheduling_is_asked_for_and_reported():
    import os

    sink = RecordingSink("rec", N)
    eng = PlaybackEngine(PROFILE, [sink]).start()
    off = PlaybackEngine(PROFILE, [RecordingSink("rec2", N)], realtime=False).start()
    try:
        assert eng.wait_until(lambda s: s.t > 0.05, 10)
        state = eng.state.realtime
        assert state.startswith(("granted (SCHED_FIFO", "refused ("))
        policy = os.sched_getscheduler(eng.thread.native_id) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
        assert (policy == os.SCHED_FIFO) == state.startswith("granted")
        assert off.state.realtime.startswith("off")
        assert os.sched_getscheduler(off.thread.native_id) == os.SCHED_OTHER
        assert eng.state.engine_watchdog.startswith("on")
    finally:
        eng.shutdown()
        off.shutdown()
    assert np.isfinite(eng.final_stats().jitter_p50_ms)
