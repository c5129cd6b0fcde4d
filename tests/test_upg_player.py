"""The on-line stepper: agreement with the batch rollout, looping, motion switches, controls."""

from __future__ import annotations

import numpy as np
import pytest

from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from core.upg.player import TEMPO_RATE, MotionPlayer
from core.upg.rollout import rollout_motion


def random_motion(seed: int, n_joints: int = 4, n_osc: int = 3, duration: float = 2.5, omega: float = 5.0):
    rng = np.random.default_rng(seed)
    joints = []
    for j in range(n_joints):
        m = int(rng.integers(0, n_osc + 1))
        disc = DiscretePart(rng.uniform(-20, 20), [0.0, 0.6, 1.9], rng.uniform(-50, 50, 3),
                            b=rng.uniform(8, 40), d=rng.uniform(2, 15))
        rhy = RhythmicPart(np.arange(1, m + 1, dtype=float), rng.uniform(-3, 3, m), [0.0, 0.45, 1.6],
                           rng.uniform(0, 15, (m, 3)), a=rng.uniform(8, 20), c=rng.uniform(2, 8))
        joints.append(JointModel(f"joint{j}", disc, rhy))
    return LearnedMotion(tuple(joints), omega=omega, duration=duration, dt=0.005)


def run(player: MotionPlayer, dt: float, n: int) -> np.ndarray:
    return np.array([player.step(dt) for _ in range(n)])


@pytest.mark.parametrize("dt, tol", [(0.001, 1e-8), (0.005, 1e-8), (0.0123, 2e-4)])
def test_player_follows_the_batch_rollout(dt, tol):
    """Same exact step maps; with knots off the tick grid the two split steps differently,
    which only moves the soft start's frozen-h^4 quadrature (second order in the step)."""
    motion = random_motion(0)
    player = MotionPlayer(motion, loop=False)
    n = int(2.4 / dt)
    out = run(player, dt, n)
    ref = rollout_motion(motion, np.arange(1, n + 1) * dt, dt=dt)
    np.testing.assert_allclose(out, ref, rtol=0, atol=tol)


def test_one_and_ten_millisecond_ticks_agree():
    motion = random_motion(1)
    fine = run(MotionPlayer(motion, loop=False), 0.001, 2400)[9::10]
    coarse = run(MotionPlayer(motion, loop=False), 0.010, 240)
    # only the soft start's quadrature differs (second order in dt); goals span 100 deg
    assert np.abs(fine - coarse).max() < 0.012


def test_tempo_scales_all_time():
    motion = random_motion(2)
    player = MotionPlayer(motion, loop=False)
    player.set_tempo(1.25, smooth=False)  # motion-time step 5 ms: the knots lie on the grid
    out = run(player, 0.004, 300)
    ref = rollout_motion(motion, 1.25 * np.arange(1, 301) * 0.004, dt=1.25 * 0.004)
    np.testing.assert_allclose(out, ref, atol=1e-8)


def test_smoothed_tempo_advances_motion_time_by_its_integral():
    player = MotionPlayer(random_motion(3, duration=50.0), loop=False)
    player.set_tempo(2.0)
    run(player, 0.01, 100)
    expected = 2.0 * 1.0 - (2.0 - 1.0) * (1 - np.exp(-TEMPO_RATE * 1.0)) / TEMPO_RATE
    assert player.time == pytest.approx(expected, rel=1e-9)
    assert player.tempo == pytest.approx(2.0 - np.exp(-TEMPO_RATE), rel=1e-9)


def test_phase_is_the_clock_phase():
    motion = random_motion(4, omega=7.0, duration=30.0)
    player = MotionPlayer(motion)
    run(player, 0.01, 137)
    assert player.phase == pytest.approx((7.0 * 1.37) % (2 * np.pi), abs=1e-9)
    assert 0.0 <= player.phase < 2 * np.pi


def test_looping_restarts_the_schedule_without_a_jump():
    motion = random_motion(5, duration=2.0)
    player = MotionPlayer(motion, loop=True)
    dt = 0.001
    out = run(player, dt, 4500)
    steps = np.abs(np.diff(out, axis=0))
    # the wrap happens at steps 2000 and 4000: no step there exceeds the largest elsewhere by much
    around_wrap = np.r_[steps[1990:2010], steps[3990:4010]]
    assert around_wrap.max() <= 1.5 * steps[100:1900].max() + 1e-9
    assert player.time == pytest.approx(0.5, abs=1e-9)
    assert not player.finished


def test_non_looping_motion_ends_at_rest_on_its_last_goal():
    motion = random_motion(6, duration=2.0)
    player = MotionPlayer(motion, loop=False)
    before = run(player, 0.01, 199)
    assert not player.finished
    out = run(player, 0.01, 600)
    assert player.finished and player.time == pytest.approx(7.99)  # the clock runs on
    last_goals = np.array([j.discrete.goals[-1] for j in motion.joints])
    np.testing.assert_allclose(out[-1], last_goals, atol=1e-3)
    # the end changes no state, only targets: no step around it is larger than during the motion
    steps = np.abs(np.diff(np.vstack([before, out]), axis=0))
    assert steps[195:215].max() <= steps[150:195].max() * 1.2 + 1e-9


def test_reset_replays_from_the_start():
    motion = random_motion(7)
    player = MotionPlayer(motion)
    first = run(player, 0.005, 300)
    player.set_amplitude(0.3)
    player.set_offset(5.0)
    player.set_tempo(2.0)
    rhythmic = next(j.name for j in motion.joints if j.rhythmic.n_oscillators)
    player.kick(rhythmic, 3.0, 2.0)
    run(player, 0.005, 50)
    player.reset()
    np.testing.assert_allclose(run(player, 0.005, 300), first, atol=1e-12)


def test_set_motion_blends_smoothly_and_fades_the_old_rhythm():
    old, new = random_motion(8, n_osc=3), random_motion(9, n_osc=2)
    player = MotionPlayer(old)
    dt = 0.002
    before = run(player, dt, 500)
    player.goto(new)
    after = run(player, dt, 5000)
    joined = np.vstack([before, after])
    steps = np.abs(np.diff(joined, axis=0))
    # rates involved: oscillators up to 3 * 5 rad/s on 15 deg, goals moving at up to b/(2e) * 100 deg/s
    assert steps[495:510].max() < 2.5
    assert player._n_fading == 0  # the old oscillators faded out and were dropped
    fresh = MotionPlayer(new)
    fresh_out = run(fresh, dt, 5000)
    # once settled, the new motion plays as if started afresh (same schedule times, locked phases)
    np.testing.assert_allclose(after[-200:], fresh_out[-200:], atol=1e-3)


def test_joints_not_modelled_hold_their_rest_pose_and_names_are_checked():
    motion = random_motion(10, n_joints=2)
    player = MotionPlayer(motion, joint_names=["head", "joint1", "joint0"], rest={"head": 12.5})
    out = run(player, 0.01, 100)
    np.testing.assert_allclose(out[:, 0], 12.5)
    np.testing.assert_allclose(out[:, 1:], rollout_motion(motion, np.arange(1, 101) * 0.01, dt=0.01)[:, ::-1], atol=1e-8)
    with pytest.raises(ValueError, match="joint0"):
        MotionPlayer(motion, joint_names=["joint1"])
    with pytest.raises(KeyError, match="nose"):
        player.kick("nose", 1.0, 0.0)
    with pytest.raises(IndexError, match="head"):
        player.kick("head", 1.0, 0.0)
    with pytest.raises(ValueError, match="tempo"):
        player.set_tempo(0.0)
    with pytest.raises(ValueError, match="offset"):
        player.set_offset([1.0, 2.0])
