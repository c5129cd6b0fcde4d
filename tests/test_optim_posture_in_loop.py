"""Oscillators carry waving, not posture: a joint lowered inside a loop gets goal changes of its own."""

from __future__ import annotations

import numpy as np
import pytest

from core.optim import fit
from core.optim.data import clip_trajectory
from core.optim.metrics import oscillator_part, score_motion
from core.trajectory import JointTrajectory
from core.upg.player import MotionPlayer
from tests.test_optim_loop_choice import smoothstep


def wave_then_lower_one_arm(seed: int, fps: float = 30.0) -> JointTrajectory:
    """5 s: both arms raised, the right forearm waves to the end; the left arm is lowered at 4.0-4.6 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(5.0 * fps) + 1) / fps
    raised = smoothstep((t - 0.3) / 0.5)
    env = smoothstep((t - 0.8) / 0.3)
    phase = 2 * np.pi * (1.1 + 0.05 * seed) * (t - 0.8)
    roll = 6 + 34 * raised + env * 15 * np.sin(phase)
    elbow = 10 + 30 * raised + env * 10 * np.sin(phase - 0.8)
    left = 20 + 120 * raised - 110 * smoothstep((t - 4.0) / 0.6)
    angles = np.column_stack([roll, elbow, left]) + rng.normal(0, 0.7, (t.size, 3))
    return JointTrajectory(t, angles, ("r_shoulder_roll", "r_elbow", "l_shoulder_pitch"), source="wave, lower left")


@pytest.mark.parametrize("learner", ["fast", "enac"])
def test_a_joint_lowered_inside_an_open_loop_does_not_swing(learner):
    for seed in range(4):
        clip = wave_then_lower_one_arm(seed)
        motion = fit(clip, learner, seed=0)
        assert motion.has_loop, seed
        t = clip.times - clip.times[0]
        osc = oscillator_part(motion, t)
        # the lowered arm holds still while the loop is held: at most a swing under its resolution
        # floor (1.5 % of its 120-degree range) ...
        assert np.abs(osc[:, 2]).max() < 1.8, (seed, np.abs(osc[:, 2]).max())
        # ... and its lowering is a goal change, so it is still reproduced; the waving arm keeps its wave
        scores = {s.joint: s for s in score_motion(motion, clip, with_rhythm=True)}
        assert scores["l_shoulder_pitch"].nrmse < 5.0, (seed, scores["l_shoulder_pitch"].nrmse)
        assert scores["r_shoulder_roll"].rhythm_share > 0.6, (seed, scores["r_shoulder_roll"].rhythm_share)


def test_while_the_loop_is_held_the_lowered_arm_holds_the_loops_posture_and_finishes_lowered():
    # The left arm is lowered in the loop's last second; the loop held, the body goes on as it was
    # for most of the loop (left arm raised, right forearm waving), and Finish lowers it again.
    clip = wave_then_lower_one_arm(0)
    motion = fit(clip, "fast", seed=0)
    left = motion.joint_names.index("l_shoulder_pitch")
    player = MotionPlayer(motion, loop=False, max_speed_dps=300.0)
    player.hold_loop(True)
    dt = 0.01
    out = np.array([player.step(dt) for _ in range(int(25.0 / dt))])
    assert player.holding
    late = out[int(15.0 / dt):]
    assert np.ptp(late[:, left]) < 1.0                                      # held still ...
    assert abs(late[-1, left] - 140.0) < 5.0, late[-1, left]               # ... raised, as in the loop
    roll = motion.joint_names.index("r_shoulder_roll")
    assert np.ptp(late[:, roll]) > 20.0                                     # still waving
    player.finish()
    rest = np.array([player.step(dt) for _ in range(int(5.0 / dt))])
    assert player.finished
    assert abs(rest[-1, left] - motion.joint("l_shoulder_pitch").discrete.goals[-1]) < 1.0   # lowered again
    # raised again when the hold begins and lowered on release, both under the speed limit
    # (the demonstrated raise itself is faster: 400 deg/s)
    after = np.vstack([out[int(motion.duration / dt) - 1:], rest])[:, left]
    assert np.abs(np.diff(after)).max() / dt < 300.0


@pytest.mark.parametrize("learner", ["fast", "enac", "cmaes", "pso", "ica", "abc"])
def test_real_clip_a_held_shoulder_lowered_in_the_loop_does_not_swing(msr_dir, learner):
    # MSR a01_s03_e01: the right shoulder held at 150 degrees while the forearm waves 1.5 cycles,
    # lowered in the clip's last 0.7 s; an open loop ran over the lowering and its oscillators
    # swung the held shoulder by 22 degrees (for as long as the loop was held). Every learner
    # shares the rule (the population learners' shoulders had rhythm shares of -560 to -934).
    clip = clip_trajectory(str(msr_dir / "a01_s03_e01_skeleton3D.txt"), "bioloid")
    motion = fit(clip, learner, seed=0)
    osc = oscillator_part(motion, clip.times - clip.times[0])
    k = clip.joints.index("r_shoulder_pitch")
    assert np.abs(osc[:, k]).max() < 2.0
    score = {s.joint: s for s in score_motion(motion, clip)}["r_shoulder_pitch"]
    assert score.nrmse < 5.0


@pytest.mark.parametrize("learner", ["fast", "enac"])
def test_real_clip_whose_loop_fitted_a_raise_and_lowering(msr_dir, learner):
    # MSR a09_s01_e02 (draw circle): a 0.54 Hz loop over the whole clip fitted the raise and the
    # lowering with every joint's oscillators (rhythm shares -2.5 to -11). Now no oscillator adds
    # motion that is not there, and the joints that left the loop keep a good fit from their own goals.
    clip = clip_trajectory(str(msr_dir / "a09_s01_e02_skeleton3D.txt"), "bioloid")
    motion = fit(clip, learner, seed=0)
    scores = score_motion(motion, clip, with_rhythm=True)
    assert min(s.rhythm_share for s in scores) >= 0.0, [(s.joint, s.rhythm_share) for s in scores]
    err = {s.joint: s.nrmse for s in scores}
    assert err["r_shoulder_pitch"] < 5.0 and max(err.values()) < 12.5, err


@pytest.mark.parametrize("learner", ["fast", "enac"])
def test_real_clip_a_joint_without_oscillators_follows_its_raise_and_lowering_inside_the_loop(msr_dir, learner):
    # MSR a02_s02_e01: an open loop from 0.37 s on; the right shoulder pitch takes no part in it (its
    # oscillators do not pay) but is raised, dipped and lowered inside it, where the shared goals
    # hold: 18.8 %. Its own goal changes pay by its criterion and fit it.
    clip = clip_trajectory(str(msr_dir / "a02_s02_e01_skeleton3D.txt"), "bioloid")
    motion = fit(clip, learner, seed=0)
    assert motion.has_loop
    assert motion.joint("r_shoulder_pitch").rhythmic.freq_ratio.size == 0
    err = {s.joint: s.nrmse for s in score_motion(motion, clip)}
    assert err["r_shoulder_pitch"] < 5.0, err
