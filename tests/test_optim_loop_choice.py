"""A loop must earn its numbers: the information criterion weighs loop + goals against goals alone."""

from __future__ import annotations

import numpy as np
import pytest

from core.optim import fit
from core.optim.data import clip_trajectory
from core.optim.metrics import oscillator_part, score_motion
from core.trajectory import JointTrajectory


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def raise_wiggle_lower(seed: int, fps: float = 15.0) -> JointTrajectory:
    """An MSR-like 2.8 s clip: raise, hold (the forearm wiggles 1.4 cycles), lower just before the end."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(2.8 * fps) + 1) / fps
    raised = smoothstep((t - 1.0) / 0.5) * (1 - smoothstep((t - 2.3) / 0.5))
    env = smoothstep((t - 1.3) / 0.3) * (1 - smoothstep((t - 2.3) / 0.3))
    pitch = 22 + 95 * raised
    roll = 6 + 18 * raised + env * 6 * np.sin(2 * np.pi * 1.1 * (t - 1.0))
    elbow = 12 + 15 * raised + env * 5 * np.sin(2 * np.pi * 1.1 * (t - 1.0) - 1.0)
    angles = np.column_stack([pitch, roll, elbow]) + rng.normal(0, 0.7, (t.size, 3))
    return JointTrajectory(t, angles, ("r_shoulder_pitch", "r_shoulder_roll", "r_elbow"), source="raise-lower")


def short_wave(seed: int, amplitude: float, fps: float = 15.0) -> JointTrajectory:
    """3 s at 15 fps: a raise, then three cycles of waving to the end of the clip."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(3.0 * fps) + 1) / fps
    raised = smoothstep((t - 0.2) / 0.4)
    env = smoothstep((t - 0.5) / 0.3)
    phase = 2 * np.pi * 1.2 * (t - 0.5)
    roll = 6 + 30 * raised + env * amplitude * np.sin(phase)
    elbow = 12 + 40 * raised + env * 0.7 * amplitude * np.sin(phase - 1.0)
    angles = np.column_stack([roll, elbow]) + rng.normal(0, 0.7, (t.size, 2))
    return JointTrajectory(t, angles, ("r_shoulder_roll", "r_elbow"), source="short wave")


def test_a_held_shoulder_gets_no_oscillation_from_a_raise_and_lower():
    # Before the criterion weighed the loop, 10 of these 20 clips got a loop and in 5 the held
    # shoulder swung 3.8-11.5 degrees: the loop ran to the clip's end, goals hold inside a loop,
    # so the oscillators took the lowering.
    for seed in range(20):
        clip = raise_wiggle_lower(seed)
        motion = fit(clip, "fast")
        osc = oscillator_part(motion, clip.times - clip.times[0])
        assert np.abs(osc[:, 0]).max() < 1.0, (seed, np.abs(osc[:, 0]).max())
        assert not motion.has_loop, seed


@pytest.mark.parametrize("amplitude", [5.0, 15.0])
def test_a_short_wave_with_three_cycles_keeps_its_loop(amplitude):
    for seed in range(5):
        motion = fit(short_wave(seed, amplitude), "fast")
        assert motion.has_loop, seed
        assert abs(motion.omega / (2 * np.pi) - 1.2) < 0.06


def one_arm_wave(seed: int, amplitude: float, cycles: float, fps: float = 15.0, f: float = 1.2) -> JointTrajectory:
    """An MSR-like clip of both arms: the right one raised and waved ``cycles`` cycles, the left one drifting."""
    rng = np.random.default_rng(seed)
    t = np.arange(int((1.2 + cycles / f) * fps) + 1) / fps
    raised = smoothstep((t - 0.1) / 0.5)
    env = smoothstep((t - 0.6) / 0.2)
    phase = 2 * np.pi * f * (t - 0.6)
    cols = [20 + 100 * raised, 10 + 30 * raised + env * amplitude * np.sin(phase),
            15 + 40 * raised + env * 0.8 * amplitude * np.sin(phase - 1.0),
            20 + 12 * smoothstep((t - 0.5) / 2.0), 8 + 11 * smoothstep((t - 0.3) / 1.5),
            12 + 10 * smoothstep((t - 1.0) / 1.5)]
    names = ("r_shoulder_pitch", "r_shoulder_roll", "r_elbow", "l_shoulder_pitch", "l_shoulder_roll", "l_elbow")
    return JointTrajectory(t, np.column_stack(cols) + rng.normal(0, 0.7, (t.size, 6)), names, source="one arm")


def test_a_short_one_arm_wave_keeps_its_loop_though_the_other_arm_does_not_wave():
    # The loop's criterion charged every scored joint for rhythm columns, so a wave of one arm paid
    # for the other arm's oscillators too: 1.5 cycles of 5 degrees got a loop in 6 of these 10
    # clips. Each joint now takes part in the loop only where that pays, as the final fit prunes.
    for seed in range(10):
        motion = fit(one_arm_wave(seed, 5.0, 1.5), "fast")
        assert motion.has_loop, seed
        left = [motion.joint(n).rhythmic.freq_ratio.size for n in ("l_shoulder_pitch", "l_shoulder_roll", "l_elbow")]
        assert sum(left) == 0, (seed, left)          # the arm that does not wave has no oscillator


@pytest.mark.parametrize("learner", ["fast", "enac"])
def test_msr_raise_and_lower_does_not_swing_the_held_shoulder(msr_dir, learner):
    # a01_s01_e02: the right arm is raised to 118 degrees, waved 1.5 cycles at the roll, lowered at
    # the end; the shoulder pitch's oscillators had 18.7 degrees of amplitude over a held pitch.
    clip = clip_trajectory(str(msr_dir / "a01_s01_e02_skeleton3D.txt"), "bioloid")
    motion = fit(clip, learner)
    osc = oscillator_part(motion, clip.times - clip.times[0])
    k = clip.joints.index("r_shoulder_pitch")
    assert np.abs(osc[:, k]).max() < 2.0


def test_a_wave_whose_clock_is_the_octave_below_keeps_its_loop(bandai_files):
    # Left-hand wave 013, its seen half: the shoulder sways once per two strokes, so the clock is
    # the octave below the 1.45 Hz wave. The loop search held only the clock's first harmonic, which
    # explains almost none of the wave, and goals alone beat that loop: the wave was lost.
    from core.optim.continuation import split_clip

    path = next(p for p in bandai_files if p.name == "dataset-2_wave-left-hand_normal_013.bvh")
    train = split_clip(clip_trajectory(str(path), "bioloid")).training()
    motion = fit(train, "fast")
    assert motion.has_loop
    assert abs(2 * motion.omega / (2 * np.pi) - 1.45) < 0.1


def test_the_last_refinement_never_ends_worse_than_the_search_by_its_own_criterion():
    # The refinement that moves each change off the grid scored its sets with columns that leave
    # out the soft start (the first 2 s): on clips of 2 s it dropped changes the search had found
    # (an MSR throw was fitted by one constant goal), 5 of these 20 clips ended worse.
    from core.optim.metrics import bandpass

    for seed in range(20):
        rng = np.random.default_rng(seed)
        t = np.arange(30) / 15.0
        w = bandpass(rng.normal(0, 1, (t.size, 2)), t, None, (0.3, 2.0))
        clip = JointTrajectory(t, 40 + 20 * w / w.std(axis=0), ("r_shoulder_pitch", "r_elbow"), source="random")
        crit = fit(clip, "fast").meta["structure"]["criterion"]
        searched = min(c for c in (crit["loop"], crit["no_loop"]) if c is not None)
        assert crit["chosen"] <= searched + 1e-3, (seed, crit)


def test_a_short_msr_throw_keeps_the_changes_the_search_found(msr_dir):
    clip = clip_trajectory(str(msr_dir / "a07_s05_e01_skeleton3D.txt"), "bioloid")
    motion = fit(clip, "fast")
    assert motion.meta["structure"]["goals"] >= 2
    err = {s.joint: s.nrmse for s in score_motion(motion, clip)}
    assert err["r_shoulder_pitch"] < 15.0, err          # one constant goal: 21.3 %


def test_a_whole_wave_that_ends_with_a_lowering_closes_its_loop_before_it(bandai_files):
    # Both arms wave for 5.5 s and are lowered in the last 0.8 s; the envelope stays high to the
    # end, the open loop cannot lower (goals hold in a loop) and lost to goals alone: no loop.
    path = next(p for p in bandai_files if p.name == "dataset-2_wave-both-hands_normal_001.bvh")
    clip = clip_trajectory(str(path), "bioloid")
    motion = fit(clip, "fast")
    assert motion.has_loop
    assert motion.loop_end is not None and motion.loop_end < clip.times[-1] - clip.times[0] - 0.5
    assert max(s.nrmse for s in score_motion(motion, clip)) < 6.0


def test_goals_alone_also_start_from_the_goal_set_the_loop_search_found(msr_dir):
    # a18_s05_e03 (tennis serve): the loop loses to goals alone, whose forward path had stopped early
    # (criterion -500.5, -501.6 after the last pass); the loop's goal sets, refined without the
    # loop, are far better (-561): the left elbow 10.8 -> 5.1 %, the left shoulder roll 6.5 -> 2.3 %.
    clip = clip_trajectory(str(msr_dir / "a18_s05_e03_skeleton3D.txt"), "bioloid")
    motion = fit(clip, "fast")
    assert not motion.has_loop
    crit = motion.meta["structure"]["criterion"]
    assert crit["chosen"] < crit["no_loop"] - 30.0, crit
    err = {s.joint: s.nrmse for s in score_motion(motion, clip)}
    assert err["l_elbow"] < 7.0 and err["l_shoulder_roll"] < 4.0, err


def test_the_forward_path_of_goals_is_walked_to_its_end(msr_dir):
    # a07_s05_e01 (1.7 s): the goal set that fits it pays only after more than four additions to
    # the forward path; stopping after four without a new best left 10.9-21.0 % on four joints.
    clip = clip_trajectory(str(msr_dir / "a07_s05_e01_skeleton3D.txt"), "bioloid")
    motion = fit(clip, "fast")
    err = {s.joint: s.nrmse for s in score_motion(motion, clip)}
    assert max(err.values()) < 6.0, err
