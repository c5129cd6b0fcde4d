"""A loop where the performer changed tempo: the longest steady run is the loop; random motion gets none."""

from __future__ import annotations

import numpy as np
import pytest

from core.optim import fit
from core.optim.metrics import bandpass
from core.optim.steady import STEADY_MIN_CYCLES, adjusted_share, steady_run
from core.optim.structure import StructureSettings
from core.trajectory import JointTrajectory
from tests.test_optim_loop_choice import smoothstep


def tempo_change_demo(f1=0.75, f2=1.25, change_at=4.5, lower_at=11.5, seconds=14.0, fps=30.0, seed=0):
    """Raise, wave at f1, then (phase-continuous) at f2, lower: two joints of one arm."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fps)) / fps
    phase = np.where(t < change_at, 2 * np.pi * f1 * t, 2 * np.pi * (f1 * change_at + f2 * (t - change_at)))
    raise_ = smoothstep((t - 0.4) / 0.8) * (1 - smoothstep((t - lower_at - 0.3) / 0.9))
    env = smoothstep((t - 1.3) / 0.3) * (1 - smoothstep((t - lower_at) / 0.3))
    shoulder = 8 + 70 * raise_ + env * 14 * np.cos(phase)
    elbow = 15 + 35 * raise_ + env * 10 * np.cos(phase - 1.1)
    angles = np.column_stack([shoulder, elbow]) + rng.normal(0, 0.5, (t.size, 2))
    return JointTrajectory(t, angles, ("r_shoulder_pitch", "r_elbow"), source="tempo change")


def noise_demo(seed: int, seconds=14.0, fps=30.0) -> JointTrajectory:
    """Random motion in the waving band (0.5-3 Hz, 10 degrees std) around a raised arm: no rhythm."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fps)) / fps
    w = bandpass(rng.normal(0, 1, (t.size, 2)), t, None, (0.5, 3.0))
    w = w / w.std(axis=0) * 10
    angles = np.column_stack([60 + w[:, 0], 40 + w[:, 1]]) + rng.normal(0, 0.5, (t.size, 2))
    return JointTrajectory(t, angles, ("r_shoulder_pitch", "r_elbow"), source="noise")


@pytest.mark.parametrize("f1, f2, change_at", [(0.75, 1.25, 5.5), (1.25, 0.75, 5.0)])
def test_a_tempo_change_while_waving_gives_a_loop_at_the_longer_steady_tempo(f1, f2, change_at):
    motion = fit(tempo_change_demo(f1, f2, change_at), "fast")
    assert motion.has_loop
    assert abs(motion.omega / (2 * np.pi) / f2 - 1) < 0.03, motion.omega / (2 * np.pi)
    # the loop lies in the second tempo's part, not across the change, and ends before the lowering
    assert motion.loop_start > change_at - 1.0 and motion.loop_end is not None and motion.loop_end < 11.8
    assert motion.loop_end - motion.loop_start >= STEADY_MIN_CYCLES / f2


def test_the_demo_performers_twenty_seconds_of_drumming_have_a_loop_to_sustain():
    # The README tour trains demo:// (20 s: drumming at 0.8, 1.2, 1.0 Hz) and plays it with --sustain;
    # one clock over the whole drumming explains a third of it, and there was no loop at all.
    from core.capture.retarget import clip_to_robot
    from core.demo import DemoPerformer

    motion = fit(clip_to_robot(DemoPerformer(seed=0, seconds=20.0).clip()), "fast")
    assert motion.has_loop
    hz = motion.omega / (2 * np.pi)
    assert min(abs(hz / f - 1) for f in (0.8, 1.2, 1.0)) < 0.05, hz
    drum = (4.0, 16.0)            # 10 % rest, 10 % raise, then 60 % drumming (core.demo)
    assert drum[0] - 0.5 < motion.loop_start and motion.loop_end is not None and motion.loop_end < drum[1] + 0.5


def test_a_short_demo_take_whose_tempo_changes_keeps_a_loop_inside_one_tempo():
    # 8 s: drumming 1.6-6.4 s at 0.8, 1.2, 1.0 Hz. The envelope's span straddles the changes and
    # passes the rhythm test, but a loop over it loses to goals alone; its steady run wins.
    from core.capture.retarget import clip_to_robot
    from core.demo import DemoPerformer

    motion = fit(clip_to_robot(DemoPerformer(seed=0, seconds=8.0).clip()), "fast")
    assert motion.has_loop
    assert 1.6 - 0.5 <= motion.loop_start and motion.loop_end is not None and motion.loop_end <= 6.4 + 0.5
    assert 0.9 < motion.omega / (2 * np.pi) < 1.3


def test_no_steady_run_is_found_in_random_motion():
    s = StructureSettings(f_min_hz=0.4, f_max_hz=4.0)
    found = []
    for seed in range(12):
        clip = noise_demo(seed)
        waves = bandpass(clip.angles - clip.angles.mean(axis=0), clip.times, None, (0.4, 4.0)) / 40.0
        if steady_run(clip.times, waves, 2 * np.pi * 1.1, (1.0, None), s, 0.5) is not None:
            found.append(seed)
    assert len(found) <= 1, found


def test_adjusted_share_discounts_short_spans():
    s = StructureSettings(f_min_hz=0.4, f_max_hz=4.0)
    assert adjusted_share(0.9, 10.0, s) > adjusted_share(0.9, 3.0, s)
    assert adjusted_share(0.6, 3.0, s) < 0.5 < adjusted_share(0.6, 20.0, s)
    assert adjusted_share(0.99, 0.5, s) == -np.inf        # fewer numbers than the fit has


def test_harmonics_stay_below_what_the_samples_can_show():
    from core.optim.structure import harmonics_below

    t15, t30 = np.arange(60) / 15.0, np.arange(60) / 30.0
    assert harmonics_below(2 * np.pi * 3.3, t15, 3) == 2      # 6.6 Hz <= 0.45 * 15 < 9.9 Hz
    assert harmonics_below(2 * np.pi * 7.0, t15, 3) == 1      # never none: the clock itself was searched
    assert harmonics_below(2 * np.pi * 1.2, t30, 3) == 3      # a wave at 30 fps keeps all three


@pytest.mark.parametrize("learner", ["fast", "enac"])
def test_no_learned_joint_swings_far_outside_what_the_performer_did(msr_files, learner):
    # Faults that made motions the performer never did: harmonics above what 15 fps can show (an elbow
    # swung from 144 to -105 degrees between samples), goals in force where the tracker had lost the
    # arm (a shoulder kept in -16..40 degrees was driven to 144 inside a 0.6 s gap), and eNAC's
    # unbounded initial value (pulled to 0 degrees when the tracker found the arm late).
    from core.optim.data import clip_trajectory
    from core.upg.rollout import rollout_motion

    worst = (0.0, "")
    for path in msr_files:
        trajectory = clip_trajectory(path)
        motion = fit(trajectory, learner)
        rollout = rollout_motion(motion, np.arange(0, motion.duration, 0.01))
        for i, joint in enumerate(motion.joint_names):
            c = trajectory.joints.index(joint)
            seen = trajectory.angles[trajectory.valid[:, c], c]
            if seen.size < 2:
                continue
            span = max(float(np.ptp(seen)), 10.0)
            beyond = max(0.0, rollout[:, i].max() - seen.max(), seen.min() - rollout[:, i].min()) / span
            worst = max(worst, (beyond, f"{path.name} {joint}"))
    assert worst[0] < 1.0, worst


def test_a_high_rate_take_is_searched_at_30_hz_and_a_very_long_one_is_refused():
    from core.optim.base import LearnError
    from core.optim.compact import search_samples
    from core.optim.data import MAX_LEARN_SECONDS, prepare
    from core.optim.fast import FastSettings

    fast = tempo_change_demo(fps=120.0)                  # 14 s at 120 fps
    problem = prepare(fast, FastSettings())
    searched = search_samples(problem)
    assert 1 / np.median(np.diff(searched.times)) == pytest.approx(30.0) and searched.times[-1] == problem.times[-1]
    slow = fit(tempo_change_demo(fps=30.0), "fast")
    quick = fit(fast, "fast")                            # the same structure, fitted on every 120 fps sample
    assert quick.has_loop and abs(quick.omega / slow.omega - 1) < 0.01 and abs(quick.loop_start - slow.loop_start) < 0.1
    t = np.arange(0, MAX_LEARN_SECONDS + 5, 1 / 15.0)
    long_take = JointTrajectory(t, np.column_stack([30 + 20 * np.sin(t)]), ("r_elbow",), source="a whole show")
    with pytest.raises(LearnError, match="a whole show: 125 s is longer than the 120 s"):
        fit(long_take, "fast")


def test_a_long_take_whose_tempo_changes_by_three_to_two_keeps_a_loop():
    # 90 s: drumming at 0.8, then 1.2, then 1.0 Hz, 18 s each. 0.8 and 1.2 Hz are the 2nd and 3rd
    # harmonics of 0.4 Hz, so the octave below the first tempo "explained" the span better than
    # 0.8 Hz did, and its clock, explaining no part of the drumming, found no loop at all.
    from core.capture.retarget import clip_to_robot
    from core.demo import DemoPerformer

    motion = fit(clip_to_robot(DemoPerformer(seed=0, seconds=90.0).clip()), "fast")
    assert motion.has_loop
    f = motion.omega / (2 * np.pi)
    assert min(abs(f / tempo - 1) for tempo in (0.8, 1.2, 1.0)) < 0.05, f
    assert motion.loop_end is not None and motion.loop_end - motion.loop_start >= 10.0
