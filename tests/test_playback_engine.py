"""The playback engine in its real thread, with recording sinks: motions, switching, e-stop, faults.

No timed assertions: the checks are on what reached the sinks, in what order,
and on the engine's state, waiting (with generous timeouts) for it to get there.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from core.errors import ServoBusError
from core.playback.engine import PlaybackEngine, PlaybackError
from core.playback.safety import EStopLatched, SafetyConfig
from core.playback.state import EngineState, Mode
from core.robot import load_profile
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from tests.test_playback_sinks import RecordingSink, SinePlayer

PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)
RATE = 100.0
MAX_STEP = PROFILE.max_speed_dps / RATE
EPS = 1e-9


def wave(goal: float = 60.0, amp: float = 20.0, name: str = "wave") -> LearnedMotion:
    """Right arm raised sideways (a goal change halfway) and waving; elbow bent."""
    joints = (
        JointModel("r_shoulder_roll", DiscretePart(0.0, [0.0, 1.0], [goal, goal * 0.5]),
                   RhythmicPart([1.0], [0.0], [0.0], [[amp]])),
        JointModel("r_elbow", DiscretePart(0.0, [0.0], [30.0]), RhythmicPart.empty()),
    )
    return LearnedMotion(joints, omega=2 * np.pi, duration=2.0, meta={"name": name})


def steps_of(sink: RecordingSink) -> np.ndarray:
    w = np.array(sink.writes())
    return np.abs(np.diff(w, axis=0))


@pytest.fixture
def engine_factory():
    made: list[PlaybackEngine] = []

    def make(sinks, **kw) -> PlaybackEngine:
        e = PlaybackEngine(PROFILE, sinks, rate_hz=kw.pop("rate_hz", RATE), **kw)
        made.append(e)
        return e.start()

    yield make
    for e in made:
        e.shutdown()


def test_switching_motions_and_source_kinds_never_jumps(engine_factory):
    sink = RecordingSink("rec", N)
    eng = engine_factory([sink])
    eng.play(wave()).result(2)
    assert eng.wait_until(lambda s: s.t > 0.8, 10)
    eng.play(wave(goal=90.0, amp=5.0, name="wave2")).result(2)   # the player's own transition
    assert eng.state.motion == "wave2"
    assert eng.wait_until(lambda s: s.t > 1.6, 10)
    centre = np.clip(PROFILE.rest_deg - 20.0, PROFILE.min_deg, PROFILE.max_deg)
    eng.play(SinePlayer(centre, amp=10.0), name="sine").result(2)  # another source: blended
    assert eng.wait_until(lambda s: s.t > 2.4, 10)
    eng.stop().result(2)
    assert eng.wait_until(lambda s: s.mode == Mode.HOLD, 10)
    state = eng.state
    assert np.allclose(state.commanded_deg, PROFILE.rest_deg, atol=0.5)
    steps = steps_of(sink)
    assert np.all(steps <= MAX_STEP + EPS)
    # Every hand-over was smooth by itself: the velocity clamp never had to act.
    assert state.counters["velocity_clamps"] == 0
    assert np.all(steps <= 0.8 * MAX_STEP)
    roll = PROFILE.joint_names.index("r_shoulder_roll")
    assert np.array(sink.writes())[:, roll].max() > 40.0          # the motion really played


def test_modulation_from_several_threads_reaches_the_player(engine_factory):
    sink = RecordingSink("rec", N)
    eng = engine_factory([sink])
    player = SinePlayer(PROFILE.rest_deg, amp=5.0)
    eng.play(player).result(2)
    futures = []

    def spam(i: int) -> None:
        for k in range(20):
            futures.append(eng.set_amplitude(0.5 + 0.01 * k))
            futures.append(eng.set_tempo(1.0 + 0.01 * i))
    threads = [threading.Thread(target=spam, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for f in futures:
        f.result(2)
    eng.set_offset(3.0).result(2)
    assert player.amplitude == pytest.approx(0.69) and player.offset == 3.0
    assert player.tempo in {1.0, 1.01, 1.02, 1.03}
    assert eng.wait_until(lambda s: s.offset_deg == 3.0 and s.amplitude == pytest.approx(0.69), 2)
    with pytest.raises(PlaybackError, match="tempo"):
        eng.set_tempo(0.0).result(2)
    assert player.tempo > 0


def test_play_once_ends_in_hold(engine_factory):
    sink = RecordingSink("rec", N)
    eng = engine_factory([sink])
    eng.play(SinePlayer(PROFILE.rest_deg, amp=5.0, duration=0.3), loop=False).result(2)
    assert eng.wait_until(lambda s: s.mode == Mode.HOLD and s.t > 0.3, 10)
    held = eng.state.commanded_deg.copy()
    n = len(sink.writes())
    assert eng.wait_until(lambda s: len(sink.writes()) > n + 10, 10)
    assert np.allclose(sink.writes()[-1], held)


def test_category0_estop_torques_off_within_one_tick_and_latches():
    # Simulated clock (the engine's own code, stepped): "within one tick" is exact, whatever the load.
    sink = RecordingSink("rec", N)
    eng = PlaybackEngine(PROFILE, [sink], estop_category=0, rate_hz=20.0, realtime=False,
                         engine_watchdog=None).start_stepped()
    eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0))
    for _ in range(8):
        eng.tick_once()
    writes_at_call = len(sink.writes())
    fut = eng.emergency_stop("test button")
    eng.tick_once()                                       # the next tick carries it out first
    fut.result(0)
    assert sink.count("torque_off") == 1
    writes_before_off = sum(1 for k, _ in sink.events[:sink.index_of("torque_off")] if k == "write")
    assert writes_before_off == writes_at_call
    state = eng.state
    assert state.mode == Mode.ESTOP and state.estop_latched and state.estop_reason == "test button"
    for _ in range(6):
        eng.tick_once()
    assert len(sink.writes()) == writes_before_off        # nothing moved while latched
    fut = eng.play(SinePlayer(PROFILE.rest_deg))
    eng.tick_once()
    with pytest.raises(EStopLatched):
        fut.result(0)
    fut = eng.rearm()
    eng.tick_once()
    fut.result(0)
    assert sink.count("torque_on") == 1
    assert eng.state.mode == Mode.HOLD and not eng.state.estop_latched
    for _ in range(5):
        eng.tick_once()
    assert len(sink.writes()) > writes_before_off + 3
    assert np.all(steps_of(sink) <= PROFILE.max_speed_dps / 20.0 + EPS)
    eng.shutdown()


def test_estop_from_another_thread_wakes_the_engine_thread(engine_factory):
    sink = RecordingSink("rec", N)
    eng = engine_factory([sink], estop_category=0, rate_hz=5.0)       # 200 ms between ticks
    eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(10)
    eng.emergency_stop("test").result(10)
    assert sink.count("torque_off") == 1 and eng.state.estop_latched
    assert eng.final_stats().wakes >= 1        # carried out between ticks, not at the next one


def test_category1_estop_holds_then_torques_off(engine_factory):
    sink = RecordingSink("rec", N)
    cfg = SafetyConfig(stop_ramp_s=0.05, torque_off_delay_s=0.3)
    eng = engine_factory([sink], estop_category=1, safety=cfg)
    eng.play(SinePlayer(PROFILE.rest_deg, amp=30.0)).result(2)
    assert eng.wait_until(lambda s: s.t > 0.3, 10)
    eng.emergency_stop("cat1").result(2)
    assert sink.count("torque_off") == 0
    assert eng.wait_until(lambda s: s.stop_phase == "torque_off", 10)
    i_stop = sink.index_of("torque_off")
    writes = [p for k, p in sink.events[:i_stop] if k == "write"]
    tail = np.array(writes[-20:])                 # the hold before torque off
    assert np.all(tail == tail[-1])
    n = len(sink.writes())
    t_off = eng.state.t
    assert eng.wait_until(lambda s: s.t > t_off + 0.2, 10)
    assert len(sink.writes()) == n                # torqued off: nothing written


@pytest.mark.parametrize("category", [0, 1])
def test_a_sink_raising_mid_playback_stops_safely(engine_factory, category):
    bad = RecordingSink("servos", N)
    good = RecordingSink("preview", N)
    bad.fail_after = 30
    cfg = SafetyConfig(torque_off_delay_s=0.2)
    eng = engine_factory([good, bad], estop_category=category, safety=cfg)
    eng.play(SinePlayer(PROFILE.rest_deg, amp=10.0)).result(2)
    assert eng.wait_until(lambda s: s.estop_latched, 10)
    state = eng.state
    assert state.mode == Mode.ESTOP
    assert state.estop_reason.startswith("servos: write_error") and "port lost" in state.estop_reason
    assert [(f.source, f.kind) for f in state.faults] == [("servos", "write_error")]
    assert eng.wait_until(lambda s: s.stop_phase == "torque_off", 10)
    assert good.count("torque_off") == 1
    t = eng.state.t
    assert eng.wait_until(lambda s: s.t > t + 0.2, 10)    # still ticking
    assert eng.running and eng.thread.is_alive()
    assert len(bad.writes()) == 30


def test_mirror_watchdog_holds_eases_to_rest_and_recovers_smoothly():
    from core.playback.targets import LiveTargets

    class Clock:
        t = 500.0

        def __call__(self):
            return self.t

    clock = Clock()
    sink = RecordingSink("rec", N)
    cfg = SafetyConfig(watchdog_ease_after_s=0.3, safe_speed_dps=60.0)
    eng = PlaybackEngine(PROFILE, [sink], rate_hz=RATE, watchdog_s=0.1, safety=cfg, realtime=False,
                         engine_watchdog=None, clock=clock).start_stepped()
    live = LiveTargets(N)
    pose = np.clip(PROFILE.rest_deg + 25.0, PROFILE.min_deg, PROFILE.max_deg)
    seen: list[str] = []
    eng.add_listener(lambda s: seen.append(s.watchdog))

    def run(ticks: int, feeding: bool) -> None:
        for _ in range(ticks):
            clock.t += 1.0 / RATE
            if feeding:
                live.put(pose, timestamp=clock.t)
            eng.tick_once()

    eng.mirror(live)
    run(300, True)
    assert np.allclose(eng.state.commanded_deg, pose, atol=0.5)
    run(300, False)                       # the source went silent: hold, then ease to rest
    assert eng.state.watchdog == "easing"
    run(300, False)
    assert np.allclose(eng.state.commanded_deg, PROFILE.rest_deg, atol=0.5)
    run(300, True)
    assert eng.state.watchdog == "ok" and np.allclose(eng.state.commanded_deg, pose, atol=0.5)
    assert "hold" in seen and "easing" in seen
    assert seen.index("hold") < seen.index("easing")
    assert np.all(steps_of(sink) <= MAX_STEP + EPS)
    assert eng.state.counters["velocity_clamps"] == 0      # engage and recovery were blended
    assert eng.state.counters["watchdog_trips"] == 1
    eng.shutdown()


def test_tick_stats_and_listener_are_consistent(engine_factory):
    sink = RecordingSink("rec", N)
    events: list[EngineState] = []
    eng = engine_factory([sink])
    eng.add_listener(events.append)
    eng.play(SinePlayer(PROFILE.rest_deg)).result(2)
    assert eng.wait_until(lambda s: s.tick_stats.ticks >= 50, 10)
    eng.hold().result(2)
    assert eng.wait_until(lambda s: s.mode == Mode.HOLD, 2)
    stats = eng.final_stats()
    assert stats.ticks >= 50 and stats.skipped >= stats.overruns >= 0
    assert 0 <= stats.jitter_p50_ms <= stats.jitter_p99_ms <= stats.jitter_max_ms
    assert stats.lateness_p50_ms <= stats.lateness_p99_ms and stats.cost_p50_ms <= stats.cost_p99_ms
    assert len(sink.writes()) == stats.ticks or abs(len(sink.writes()) - stats.ticks) <= 1
    # Events, not ticks: play and hold, maybe a first snapshot; never one per tick.
    modes = [e.mode for e in events]
    assert Mode.PLAY in modes and modes[-1] == Mode.HOLD and len(events) < 10


def test_a_sink_that_cannot_open_makes_start_fail_clearly():
    good = RecordingSink("preview", N)

    class Broken(RecordingSink):
        def open(self) -> None:
            raise ServoBusError("cannot open /dev/ttyUSB9: no such device")
    eng = PlaybackEngine(PROFILE, [good, Broken("servos", N)])
    with pytest.raises(PlaybackError, match="servos.*ttyUSB9"):
        eng.start()
    assert good.count("close") == 1
    eng.shutdown()


def test_a_failing_source_holds_and_reports(engine_factory):
    class Exploding(SinePlayer):
        def step(self, dt):
            if self.time > 0.2:
                raise RuntimeError("model blew up")
            return super().step(dt)
    sink = RecordingSink("rec", N)
    eng = engine_factory([sink])
    eng.play(Exploding(PROFILE.rest_deg)).result(2)
    assert eng.wait_until(lambda s: s.mode == Mode.HOLD and s.faults, 10)
    state = eng.state
    assert not state.estop_latched
    assert state.faults[0].kind == "source_error" and "model blew up" in state.faults[0].message
    assert eng.running


def test_live_targets_box_keeps_the_latest_and_all_nan_is_not_fresh():
    from core.playback.targets import LiveTargets, MirrorTargets
    live = LiveTargets(N)
    src = MirrorTargets(live)
    assert np.all(np.isnan(src.next(0.01))) and src.last_timestamp() is None
    assert live.put(np.zeros(N), timestamp=10.0) and live.put(np.ones(N), timestamp=11.0)
    assert not live.put(np.zeros(N + 1)) and live.dropped == 1
    assert np.array_equal(src.next(0.01), np.ones(N)) and src.last_timestamp() == 11.0
    live.put(np.full(N, np.nan), timestamp=12.0)         # tracking lost: not fresh
    assert src.last_timestamp() == 11.0 and live.latest().seq == 3
    with pytest.raises(ValueError):
        live.latest().targets_deg[0] = 5.0                # shared read-only with the engine


def test_blend_leaves_with_zero_velocity_and_never_overshoots():
    from core.playback.targets import CriticallyDampedBlend
    blend = CriticallyDampedBlend(np.zeros(N), settle_s=0.5)
    goal = np.full(N, 10.0)
    goal[0] = np.nan                                     # no target: stays at the frozen pose
    out = np.array([blend.apply(goal, 0.01) for _ in range(100)])
    assert np.all(out[:, 0] == 0.0)
    y = out[:, 1]
    assert y[0] < 0.2 and np.all(np.diff(y) >= 0) and np.all(y <= 10.0)
    assert y[59] > 9.9 and blend.done            # about settle_s to 99 %


def test_bad_motions_and_offsets_are_refused_with_the_reason(engine_factory):
    eng = engine_factory([RecordingSink("rec", N)])
    bad = LearnedMotion((JointModel("tail", DiscretePart(0.0, [0.0], [1.0]), RhythmicPart.empty()),),
                        omega=1.0, duration=1.0)
    with pytest.raises(PlaybackError, match="tail"):
        eng.play(bad).result(2)
    with pytest.raises(PlaybackError, match="one value per joint"):
        eng.set_offset(np.zeros(3)).result(2)
    assert eng.state.mode == Mode.HOLD


def test_switch_interval_is_lowered_while_engines_run_and_restored_after():
    import sys
    before = sys.getswitchinterval()
    a = PlaybackEngine(PROFILE, [RecordingSink("a", N)]).start()
    b = PlaybackEngine(PROFILE, [RecordingSink("b", N)]).start()
    try:
        assert sys.getswitchinterval() <= 0.0005 + 1e-9
        a.shutdown()
        assert sys.getswitchinterval() <= 0.0005 + 1e-9      # b still runs
    finally:
        a.shutdown()
        b.shutdown()
    assert sys.getswitchinterval() == pytest.approx(before)


@pytest.mark.parametrize("rate", [0.0, -10.0, float("nan"), 5000.0])
def test_a_tick_rate_the_loop_cannot_keep_is_refused(rate):
    with pytest.raises(PlaybackError, match="tick rate must be above 0 and at most 1000 Hz"):
        PlaybackEngine(PROFILE, [RecordingSink("r", len(PROFILE.joints))], rate_hz=rate, realtime=False)
