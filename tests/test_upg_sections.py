"""Motions that keep their rhythm: a learned wave plays on, joints stay in step, loops are held and finished."""

from __future__ import annotations

import numpy as np
import pytest

from core.optim import fit
from core.trajectory import JointTrajectory
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from core.upg.player import MotionPlayer
from tests.test_optim_loop_choice import smoothstep


def wave_demo(freq_hz=1.3, amp=15.0, phase_deg=70.0, seconds=8.0, fps=30.0, noise=0.5, seed=0,
              lower_at: float | None = None) -> JointTrajectory:
    """A demonstration not made by the model: raise (smoothstep), wave with a 2nd harmonic, optional lower."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fps)) / fps
    w = 2 * np.pi * freq_hz
    raise_ = smoothstep((t - 0.3) / 0.8)
    env = smoothstep((t - 1.0) / 0.4)
    if lower_at is not None:
        env = env * (1 - smoothstep((t - lower_at) / 0.3))
        raise_ = raise_ * (1 - smoothstep((t - lower_at - 0.2) / 0.8))
    shoulder = 5 + 75 * raise_ + env * (amp * np.cos(w * t) + 0.25 * amp * np.cos(2 * w * t + 0.5))
    elbow = 20 + 30 * raise_ + env * 0.6 * amp * np.cos(w * t - np.radians(phase_deg))
    angles = np.column_stack([shoulder, elbow]) + rng.normal(0, noise, (t.size, 2))
    return JointTrajectory(t, angles, ("r_shoulder_pitch", "r_elbow"), source="synthetic wave")


def fundamental(t: np.ndarray, y: np.ndarray, omega: float) -> tuple[float, float]:
    """Amplitude and phase (rad) of the component at ``omega`` (least squares with an offset)."""
    a = np.column_stack([np.cos(omega * t), np.sin(omega * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(np.hypot(c[0], c[1])), float(np.arctan2(-c[1], c[0]))


def dominant_hz(y: np.ndarray, fs: float) -> float:
    """Frequency of the largest FFT peak, refined by a parabola through its neighbours."""
    x = (y - y.mean()) * np.hanning(y.size)
    n = 1 << 18
    p = np.abs(np.fft.rfft(x, n))
    k = int(np.argmax(p[1:])) + 1
    a, b, c = np.log(p[k - 1:k + 2])
    return (k + 0.5 * (a - c) / (a - 2 * b + c)) * fs / n


def play(player: MotionPlayer, seconds: float, dt: float = 0.01) -> np.ndarray:
    return np.array([player.step(dt) for _ in range(int(round(seconds / dt)))])


@pytest.mark.parametrize("learner", ["fast", "enac"])     # ours, and the paper's learner
def test_learned_wave_keeps_its_frequency_and_amplitude_for_a_minute(learner):
    demo = wave_demo()
    motion = fit(demo, learner)
    assert motion.has_loop and motion.loop_end is None          # the demonstration ends still waving
    ratios = np.concatenate([j.rhythmic.freq_ratio for j in motion.joints])
    assert np.all(ratios == np.round(ratios))                   # one clock, integer harmonics
    player = MotionPlayer(motion, loop=True)
    out = play(player, 62.0)
    tail = out[-1000:, 0]                                       # the last 10 s of a minute's playing
    t = np.arange(tail.size) * 0.01
    f = dominant_hz(tail, 100.0)
    assert f == pytest.approx(1.3, rel=0.02)
    amp, _ = fundamental(t, tail, 2 * np.pi * f)
    assert amp == pytest.approx(15.0, rel=0.02)
    assert np.mean(tail) == pytest.approx(80.0, abs=1.5)        # the raised posture holds


@pytest.mark.parametrize("learner", ["fast", "enac"])
def test_phase_offset_between_joints_holds_after_a_minute_a_tempo_change_and_a_kick(learner):
    motion = fit(wave_demo(phase_deg=70.0), learner)
    player = MotionPlayer(motion, loop=True)
    w = motion.omega

    def offset_deg(tempo: float) -> float:
        seg = play(player, 4.0)
        t = np.arange(seg.shape[0]) * 0.01
        _, p0 = fundamental(t, seg[:, 0], tempo * w)
        _, p1 = fundamental(t, seg[:, 1], tempo * w)
        return float(np.degrees((p0 - p1 + np.pi) % (2 * np.pi) - np.pi))

    play(player, 56.0)
    assert offset_deg(1.0) == pytest.approx(70.0, abs=5.0)
    player.set_tempo(1.4)
    play(player, 3.0)                                            # the tempo filter settles
    assert offset_deg(1.4) == pytest.approx(70.0, abs=5.0)
    r, _, _ = player.oscillator_state("r_elbow")
    player.kick("r_elbow", 0.8 * r, -0.5 * r)
    play(player, 3.0)
    assert offset_deg(1.4) == pytest.approx(70.0, abs=5.0)


def test_sustain_then_finish_plays_the_outro_into_its_final_pose_without_a_jump():
    demo = wave_demo(seconds=7.0, lower_at=5.0)
    motion = fit(demo, "fast")
    assert motion.has_loop and motion.loop_end is not None and motion.section("outro") is not None
    max_speed = 300.0                                            # deg/s, the safety layer's kind of limit
    dt = 0.01
    player = MotionPlayer(motion, loop=False, max_speed_dps=max_speed)
    player.hold_loop(True)
    held = play(player, motion.loop_end + 20.0, dt)
    assert player.holding and player.section == "loop"
    t = np.arange(held.shape[0]) * dt
    late = t > motion.loop_end + 10.0
    assert dominant_hz(held[late, 0], 1 / dt) == pytest.approx(1.3, rel=0.03)   # still waving
    player.finish()
    rest = play(player, 8.0, dt)
    assert player.finished
    final_goals = np.array([j.discrete.goals[-1] for j in motion.joints])
    np.testing.assert_allclose(rest[-1], final_goals, atol=0.5)
    steps = np.abs(np.diff(np.vstack([held, rest]), axis=0))
    assert steps.max() <= max_speed * dt                          # no step the safety layer would have to clip
    # the handover is as smooth as the held loop itself
    assert steps[held.shape[0] - 5:held.shape[0] + 5].max() <= 1.2 * steps[:held.shape[0]].max() + 1e-9


def test_playing_once_without_hold_follows_the_demonstration_through_the_outro():
    demo = wave_demo(seconds=7.0, lower_at=5.0)
    motion = fit(demo, "fast")
    player = MotionPlayer(motion, loop=False)
    n = demo.times.size - 1
    out = np.array([player.step(1 / 30) for _ in range(n)])
    ref = demo.angles[1:]
    err = np.sqrt(np.mean((out - ref) ** 2, axis=0)) / np.ptp(demo.angles, axis=0)
    assert np.all(err < 0.06)
    assert player.finished or player.section == "outro"


@pytest.mark.parametrize("learner", ["fast", "enac", "pso", "ica", "abc", "cmaes"])
def test_raise_hold_lower_learns_a_few_goals_not_a_dense_grid(learner):
    # The same structure for every learner (issue 11): not one goal per 0.1 s, for any of them.
    t = np.arange(0, 6.0, 1 / 30)
    rng = np.random.default_rng(3)
    up = smoothstep((t - 0.8) / 0.7)
    down = smoothstep((t - 3.8) / 0.9)
    shoulder = 10 + 90 * up - 70 * down
    elbow = 15 + 40 * up - 40 * down
    demo = JointTrajectory(t, np.column_stack([shoulder, elbow]) + rng.normal(0, 0.4, (t.size, 2)),
                           ("r_shoulder_pitch", "r_elbow"), source="raise-hold-lower")
    motion = fit(demo, learner)
    for joint in ("r_shoulder_pitch", "r_elbow"):
        n_goals = motion.joint(joint).discrete.goals.size
        assert 3 <= n_goals <= 5, (joint, motion.joint(joint).discrete.goal_times)
    assert not motion.has_loop


def test_a_looping_motion_without_a_loop_returns_to_its_start_within_the_speed_limit():
    # two 60-degree steps at b = 12 peak at 60 * 12 / (2 e) = 132 deg/s; going back 120 degrees at once would be 265
    disc = DiscretePart(0.0, [0.0, 0.5, 1.2], [0.0, 60.0, 120.0], b=12.0, d=10.0)
    motion = LearnedMotion((JointModel("j", disc, RhythmicPart.empty()),), omega=2 * np.pi, duration=2.0)
    dt = 0.01
    player = MotionPlayer(motion, loop=True, max_speed_dps=200.0)
    out = play(player, 12.0, dt)[:, 0]
    steps = np.abs(np.diff(out))
    assert steps.max() <= 200.0 * dt
    first_end = int(2.0 / dt)
    back = first_end + int(np.argmin(out[first_end:first_end + 500]))
    assert out[back] < 2.0 and out[back:].max() > 110.0           # it does go back, and plays again


def test_hold_requested_during_the_outro_does_not_jump_back():
    motion = fit(wave_demo(seconds=7.0, lower_at=5.0), "fast")
    player = MotionPlayer(motion, loop=False)
    out = list(play(player, motion.loop_end + 0.5))
    player.hold_loop(True)
    out += list(play(player, 2.0))
    steps = np.abs(np.diff(np.array(out), axis=0))
    assert not player.holding and steps.max() < 5.0


def test_the_engine_holds_and_finishes_a_loop_through_the_safety_layer():
    from core.playback.engine import PlaybackEngine
    from core.robot import load_profile
    from tests.test_playback_sinks import RecordingSink

    profile = load_profile("bioloid")
    motion = fit(wave_demo(seconds=7.0, lower_at=5.0), "fast")
    sink = RecordingSink("rec", len(profile.joints))
    engine = PlaybackEngine(profile, [sink], rate_hz=100.0).start()
    try:
        engine.hold_loop(True).result(10)
        engine.play(motion, loop=False).result(10)
        held = engine.wait_until(lambda s: (s.holding and s.section == "loop") or s.estop_latched, 60.0)
        st = engine.state
        assert held and not st.estop_latched, (st.mode, st.section, st.holding, st.estop_reason,
                                               [f.message for f in st.faults])
        t_held = engine.state.t
        # 3 s more of engine time, still held (a latched stop ends the wait and says why)
        assert engine.wait_until(lambda s: s.t > t_held + 3.0 or s.estop_latched, 120.0)
        assert not engine.state.estop_latched, engine.state.estop_reason
        assert engine.state.holding and engine.state.mode == "play"
        engine.finish().result(10)
        assert engine.wait_until(lambda s: s.mode == "hold", 60.0)                     # played out, then holds
    finally:
        engine.shutdown()
    writes = np.array(sink.writes())
    k = profile.joint_names.index("r_shoulder_pitch")
    final = motion.joint("r_shoulder_pitch").discrete.goals[-1]
    assert abs(writes[-1, k] - final) < 1.0
    steps = np.abs(np.diff(writes, axis=0))
    assert np.all(steps <= profile.max_speed_dps / 100.0 + 1e-9)


def test_play_sustain_holds_then_finishes_from_the_command_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    motion = fit(wave_demo(seconds=7.0, lower_at=5.0), "fast")
    path = tmp_path / "wave.json"
    path.write_text(motion.to_json())
    repo = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-m", "core", "play", str(path), "--sink", "mujoco", "--sustain", "1.5",
                        "--status-every", "0"], cwd=repo, capture_output=True, text=True, timeout=240,
                       env={**__import__("os").environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    assert "holding the loop" in out and "finishing into the outro" in out, out
    assert out.index("holding the loop") < out.index("finishing into the outro")
    bad = subprocess.run([sys.executable, "-m", "core", "play", str(path), "--sink", "mujoco", "--sustain", "1",
                          "--once"], cwd=repo, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--sustain" in bad.stderr


def test_sections_are_described_for_people():
    from core.upg.sections import describe_sections

    looped = fit(wave_demo(seconds=8.0), "fast")
    text = describe_sections(looped)
    assert text.startswith("intro 0.0-") and "loop " in text and f"{looped.omega / (2 * np.pi):.2f} Hz" in text
    still = JointTrajectory(np.arange(60) / 30.0, np.column_stack([np.linspace(10, 60, 60)]), ("r_elbow",))
    assert describe_sections(fit(still, "fast")).endswith("no loop (a discrete motion: it plays once)")


def held_ramp_motion() -> LearnedMotion:
    """A waving elbow and a shoulder whose goal ramps 20 -> 100 over 1-3 s, across the loop's end at 2 s.

    The goal in force over 3-4 s, 130, lies past the final posture (a goal may aim beyond the
    posture it drives to); it is still in force at the loop's end for a second shoulder joint.
    """
    ramp = JointModel("r_shoulder_pitch", DiscretePart(20.0, np.array([0.0, 1.0, 3.5]), np.array([20.0, 100.0, 60.0]),
                                                       8.0, 10.0, np.array([0.0, 2.0, 0.0])), RhythmicPart.empty())
    far = JointModel("l_shoulder_pitch", DiscretePart(10.0, np.array([0.0, 1.5, 2.5]), np.array([10.0, 130.0, 40.0]),
                                                      8.0, 10.0), RhythmicPart.empty())
    wave = JointModel("r_elbow", DiscretePart(30.0, np.array([0.0]), np.array([30.0]), 20.0, 10.0),
                      RhythmicPart(np.array([1.0]), np.array([0.0]), np.array([0.0, 0.5, 2.0]),
                                   np.array([[0.0, 10.0, 0.0]]), 10.0, 5.0))
    return LearnedMotion((ramp, far, wave), 2 * np.pi * 1.0, 4.5, 0.01, loop_start=0.5, loop_end=2.0)


def test_a_held_loop_pauses_a_goal_ramp_and_holds_each_joint_inside_the_loop():
    # Held, the schedule stops at the loop's end: a ramp under way kept moving its goal at its rate
    # (a learned shoulder's goal reached 4660 degrees after 10 s), and a joint settled on a goal past
    # the range it was driving through.
    motion = held_ramp_motion()
    player = MotionPlayer(motion, loop=False)
    player.hold_loop(True)
    dt = 0.01
    out = play(player, 2.0 + 20.0, dt)
    assert player.holding
    in_loop = out[int(round(0.5 / dt)):int(round(2.0 / dt))]
    late = out[-500:]
    for k in (0, 1):
        assert np.ptp(late[:, k]) < 0.5                                      # held still ...
        # ... at a posture the loop went through, not on a goal past it (130) nor run off
        assert in_loop[:, k].min() - 1.0 <= late[-1, k] <= in_loop[:, k].max() + 1.0, (k, late[-1, k])
    assert np.ptp(late[:, 2]) > 15.0                                         # the elbow still waves
    player.finish()
    rest = play(player, 6.0, dt)
    assert player.finished
    assert abs(rest[-1, 0] - 60.0) < 0.5 and abs(rest[-1, 1] - 40.0) < 0.5   # the outro as demonstrated
    assert np.abs(np.diff(np.vstack([out, rest]), axis=0)).max() < 2.0       # no jump at the release


def test_held_excess_measures_a_held_loop_against_the_demonstrated_range():
    from core.optim.metrics import held_excess
    from core.upg.rollout import rollout_motion

    motion = held_ramp_motion()
    t = np.arange(0.0, motion.duration, 1 / 30)
    demo = JointTrajectory(t, rollout_motion(motion, t, motion.dt), motion.joint_names, source="the motion itself")
    held = held_excess(motion, demo)
    assert set(held) == {"r_shoulder_pitch", "l_shoulder_pitch", "r_elbow"}
    assert max(held.values()) < 5.0, held          # the old player: the ramp's goal ran off (595 %)
    no_loop = LearnedMotion(motion.joints, motion.omega, motion.duration, motion.dt)
    assert held_excess(no_loop, demo) == {}


def test_after_finish_the_outro_plays_as_demonstrated_at_its_own_phase():
    # Release waits for the clock to come round to the hold point's phase, then motion time goes back by
    # whole periods: the outro is the demonstration's, oscillators and all. Released at once (at any
    # phase), the outro would start from another point of the wave than the one it was demonstrated from.
    from core.optim.synthetic import synthetic_motion
    from core.upg.rollout import rollout_motion

    motion = synthetic_motion(freq_hz=1.0, duration=4.0)        # loop 0.9-3.0 s, outro (lowering) after it
    player = MotionPlayer(motion, loop=False)
    player.hold_loop(True)
    dt = 0.01
    play(player, 8.37, dt)                                       # held, at some phase of the clock
    assert player.holding
    player.finish()
    outs, taus = [], []
    while not player.finished:
        outs.append(player.step(dt))
        taus.append(player.time)
        assert len(outs) < 1000
    outs, taus = np.array(outs), np.array(taus)
    outro = (taus > motion.loop_end + 0.05) & (taus <= motion.duration)
    assert outro.sum() > 50
    demo = rollout_motion(motion, taus[outro], dt)
    assert np.abs(outs[outro] - demo).max() < 0.5               # degrees, against a 15-degree wave
