"""Game modes: Command plays the bound motion on the emulator (never while the e-stop is latched); Copy me scores."""

from __future__ import annotations

import time

import numpy as np
import pytest

from core.capture.pipeline import clip_to_robot
from core.game.copy_me import CopyRound, add_high_score, score_take
from core.game.demo_gestures import GesturePerformer, teaching_vocabulary
from core.game.modes import CommandMode, LiveCopyScorer
from core.game.spotter import GestureSpotter, train_spotter_recogniser
from core.game.vocabulary import STOP_RESPONSE
from core.io.library import Library, Motion
from core.playback.engine import PlaybackEngine
from core.robot import load_profile
from tests.test_playback_engine import wave

emulator = pytest.importorskip("core.io.dynamixel.emulator")
dxl_sink = pytest.importorskip("core.io.dynamixel.sink")

PROFILE = load_profile("bioloid")
#: Reply-timeout slack: the shared 2-core machine may run the emulator thread late.
LATENCY_MS = 100
SYNC_WRITE = 0x83


@pytest.fixture(scope="module")
def spotter_parts():
    vocab = teaching_vocabulary(seed=100)
    return train_spotter_recogniser(vocab.training_takes(), vocab.symmetric_names())


@pytest.fixture
def bus():
    emu = emulator.ServoEmulator(protocol=1, ids=PROFILE.servo_ids, realtime=True).start()
    sink = dxl_sink.sink_for_port(emu.device_path, PROFILE, latency_ms=LATENCY_MS,
                                  tick_budget_s=0.005 + LATENCY_MS / 1000)
    engine = PlaybackEngine(PROFILE, [sink], estop_category=0).start()
    yield emu, engine
    engine.shutdown()
    emu.stop()


def _library() -> Library:
    lib = Library()
    lib.add(Motion(name="bow", model=wave(name="bow")))
    return lib


def _perform(mode: CommandMode, script, seed: int = 5) -> list:
    clip = GesturePerformer(script, seed=seed).clip()
    out = []
    for i in range(clip.n_frames):
        out += mode.push(clip.frame(i))
    return out


def test_command_mode_plays_the_bound_motion_on_the_emulator(spotter_parts, bus):
    emu, engine = bus
    recogniser, lengths = spotter_parts
    lib = _library()
    mode = CommandMode(GestureSpotter(recogniser, lengths), engine, lib.get, {"wave": "bow", "halt": None})
    assert engine.wait_until(lambda s: s.mode == "hold", 20)
    outcomes = _perform(mode, [("idle", 2.0), ("wave", 2.0), ("idle", 2.0)])
    assert [(o.event.name, o.action, o.motion, o.reason) for o in outcomes] == [("wave", "play", "bow", "")]
    assert engine.wait_until(lambda s: s.motion == "bow" and s.mode == "play", 10)
    # The motion's goals reach the servos (through the safety layer: the engine is the only writer):
    # the held pose's Sync Writes go out anyway, so the servo's goal must follow the motion's path,
    # a raise of the shoulder roll towards 60 degrees, not the rest pose's 0.
    sid = PROFILE.joints[PROFILE.joint_names.index("r_shoulder_roll")].servo_id
    rest = PROFILE.degrees_to_positions(PROFILE.rest_deg)[PROFILE.joint_names.index("r_shoulder_roll")]
    raised = PROFILE.degrees_to_positions(np.where(np.array(PROFILE.joint_names) == "r_shoulder_roll", 30.0,
                                                   PROFILE.rest_deg))[PROFILE.joint_names.index("r_shoulder_roll")]
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and abs(emu.register(sid, "goal_position") - rest) < abs(raised - rest):
        time.sleep(0.02)
    assert abs(emu.register(sid, "goal_position") - rest) >= abs(raised - rest)   # past 30 degrees of the raise


def test_command_mode_never_plays_while_the_emergency_stop_is_latched(spotter_parts, bus):
    emu, engine = bus
    recogniser, lengths = spotter_parts
    lib = _library()
    mode = CommandMode(GestureSpotter(recogniser, lengths), engine, lib.get, {"wave": "bow"})
    engine.emergency_stop("test").result(5)
    latched = time.monotonic()
    outcomes = _perform(mode, [("idle", 2.0), ("wave", 2.0), ("idle", 2.0)])
    assert [(o.event.name, o.action) for o in outcomes] == [("wave", "refused")]
    assert "emergency stop" in outcomes[0].reason
    t = engine.state.t
    assert engine.wait_until(lambda s: s.t > t + 0.3, 20)
    assert engine.state.estop_latched and engine.state.motion is None
    assert [p for p in emu.packets(since=latched) if p.instruction == SYNC_WRITE] == []


def test_a_gesture_bound_to_stop_eases_the_robot_to_rest(spotter_parts):
    from tests.test_playback_sinks import RecordingSink

    recogniser, lengths = spotter_parts
    lib = _library()
    engine = PlaybackEngine(PROFILE, [RecordingSink("rec", len(PROFILE.joints))], estop_category=0).start()
    try:
        mode = CommandMode(GestureSpotter(recogniser, lengths), engine, lib.get, {"raise": STOP_RESPONSE})
        engine.play(lib.get("bow").model, loop=True, name="bow").result(5)
        outcomes = _perform(mode, [("idle", 2.0), ("raise", 1.8), ("idle", 2.0)])
        assert [(o.event.name, o.action, o.reason) for o in outcomes] == [("raise", "stop", "")]
        assert engine.wait_until(lambda s: s.motion is None and s.mode in ("stop", "hold"), 10)
    finally:
        engine.shutdown()


def test_copy_me_scores_the_same_motion_higher_than_a_different_one():
    reference = clip_to_robot(GesturePerformer([("idle", 0.5), ("wave", 2.0), ("idle", 0.5)], seed=1).clip(),
                              PROFILE)
    scores = {}
    for gesture in ("wave", "raise", "flap"):
        clip = GesturePerformer([("idle", 0.8), (gesture, 2.2), ("idle", 0.3)], seed=7).clip()
        live = LiveCopyScorer(reference, PROFILE)
        partial = [s for s in (live.push(clip.frame(i)) for i in range(clip.n_frames)) if s is not None]
        assert partial and all(0.0 <= s.total <= 100.0 for s in partial)   # a live score along the way
        scores[gesture] = live.final()
    assert scores["wave"].total > 80.0
    assert scores["wave"].total > scores["raise"].total + 20 and scores["wave"].total > scores["flap"].total + 20
    assert set(scores["wave"].per_joint) >= {"r_shoulder_pitch", "r_elbow"}   # the per-joint breakdown
    assert all(0.0 <= v <= 100.0 for v in scores["raise"].per_joint.values())


def test_copy_me_forgives_timing_but_not_shape():
    ref_clip = GesturePerformer([("idle", 0.5), ("punch", 1.2), ("idle", 0.5)], seed=1).clip()
    slow_clip = GesturePerformer([("idle", 0.9), ("punch", 1.7), ("idle", 0.2)], seed=1).clip()
    reference = clip_to_robot(ref_clip, PROFILE)
    assert score_take(reference, clip_to_robot(slow_clip, PROFILE)).total > 85.0


def test_a_round_sums_its_scores_and_the_high_score_table_keeps_the_best():
    rnd = CopyRound(["a", "b"])
    reference = clip_to_robot(GesturePerformer([("wave", 2.0)], seed=1).clip(), PROFILE)
    rnd.add(score_take(reference, reference))
    assert rnd.current == "b" and not rnd.done
    rnd.add(score_take(reference, reference))
    assert rnd.done and rnd.total == pytest.approx(200.0)
    table = [{"player": "old", "total": 50.0, "motions": 2, "date": "2026-01-01T00:00:00+00:00"}, {"bad": 1}]
    table = add_high_score(table, "ana", rnd.total, 2)
    assert [e["player"] for e in table] == ["ana", "old"]
    for k in range(12):
        table = add_high_score(table, f"p{k}", float(k), 2)
    assert len(table) == 10 and table[0]["player"] == "ana"
