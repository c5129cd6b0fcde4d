"""A held loop goes on as its steady part went: the posture it kept, a swing no wider than its last cycle."""

from __future__ import annotations

import numpy as np
import pytest

from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from core.upg.player import MotionPlayer
from core.upg.rollout import rollout_motion
from core.upg.held import held_cycle_trim, held_output, hold_point


def play(player: MotionPlayer, seconds: float, dt: float = 0.01) -> np.ndarray:
    return np.array([player.step(dt) for _ in range(int(round(seconds / dt)))])


def held(motion: LearnedMotion, seconds: float = 10.0) -> np.ndarray:
    """The last 5 s of the motion played with its loop held ``seconds`` past its end."""
    player = MotionPlayer(motion, loop=False)
    player.hold_loop(True)
    out = play(player, motion.duration + seconds)
    assert player.holding
    return out[-500:]


def wave_then_lowering() -> LearnedMotion:
    """An open loop (to the motion's end) that waves raised for 4.5 s, then lowers inside the loop."""
    shoulder = JointModel("r_shoulder_pitch", DiscretePart(10.0, np.array([0.0, 0.5, 5.5]),
                                                           np.array([10.0, 100.0, 15.0]), 10.0, 10.0),
                          RhythmicPart.empty())
    elbow = JointModel("r_elbow", DiscretePart(20.0, np.array([0.0, 0.5, 5.5]), np.array([20.0, 60.0, 20.0]), 10.0, 10.0),
                       RhythmicPart(np.array([1.0]), np.array([0.0]), np.array([0.0, 1.0]), np.array([[0.0, 15.0]]),
                                    10.0, 5.0))
    return LearnedMotion((shoulder, elbow), 2 * np.pi * 1.2, 6.5, 0.01, loop_start=1.0, loop_end=None)


def test_a_lowering_inside_an_open_loop_is_not_where_the_held_loop_waves():
    # Held at the posture of the loop's end, the arm sat lowered and waved there (the old player:
    # shoulder 18 degrees, elbow swinging 7..37 about the lowered posture)
    late = held(wave_then_lowering())
    assert np.ptp(late[:, 0]) < 0.5 and abs(late[-1, 0] - 100.0) < 2.0       # the shoulder raised, as it waved
    assert abs(0.5 * (late[:, 1].max() + late[:, 1].min()) - 60.0) < 2.0     # the elbow waves about 60 ...
    assert abs(np.ptp(late[:, 1]) - 30.0) < 1.0                              # ... with its own amplitude


def test_finishing_after_the_held_wave_ends_lowered_again():
    motion = wave_then_lowering()
    player = MotionPlayer(motion, loop=False)
    player.hold_loop(True)
    out = play(player, motion.duration + 5.0)
    player.finish()
    rest = play(player, 6.0)
    assert player.finished
    assert abs(rest[-1, 0] - 15.0) < 1.0 and abs(rest[-1, 1] - 20.0) < 1.5  # the demonstrated final pose
    assert np.abs(np.diff(np.vstack([out, rest]), axis=0)).max() < 2.5       # no jump, either way (at 100 Hz)


def test_an_open_loop_is_held_before_its_final_lowering():
    # The loop runs to the motion's end, through the lowering at 5.5 s: held at the end, the arm
    # came down (as demonstrated) and then went back up to wave (before: it waved lowered)
    motion = wave_then_lowering()
    point = hold_point(motion)
    assert 5.4 <= point <= 5.6, point
    wavy = cancelled_wave()     # goals that swing: the last time they pass their median, in the last period
    assert wavy.duration - 1.0 <= hold_point(wavy) <= wavy.duration
    closed = LearnedMotion(motion.joints, motion.omega, motion.duration, motion.dt, loop_start=1.0, loop_end=4.0)
    assert hold_point(closed) == 4.0
    assert hold_point(LearnedMotion(motion.joints, motion.omega, motion.duration, motion.dt)) is None
    late = held(motion)
    t = np.arange(0.0, motion.duration + 10.0, 0.01)
    out = held_output(motion, t)
    assert np.all(out[t > 1.5, 0] > 95.0)                                    # never lowered while held
    assert np.all(late[:, 0] > 99.0)


def test_the_learners_resolution_floor_is_the_held_posture_tolerance():
    from core.optim.goals import RESOLUTION_DEG, RESOLUTION_SHARE
    from core.upg.held import AT_POSTURE_DEG, AT_POSTURE_SHARE

    assert (AT_POSTURE_DEG, AT_POSTURE_SHARE) == (RESOLUTION_DEG, RESOLUTION_SHARE)


def test_held_output_is_the_rollout_until_the_hold_then_the_held_loop():
    motion = wave_then_lowering()
    t = np.arange(0.0, motion.duration + 6.0, 1 / 30)
    out = held_output(motion, t)
    before = t <= hold_point(motion)
    np.testing.assert_allclose(out[before], rollout_motion(motion, t[before]), atol=0.01)
    late = out[t > motion.duration + 3.0]
    assert np.all(np.abs(late[:, 0] - 100.0) < 2.0) and np.ptp(late[:, 1]) > 25.0
    with pytest.raises(ValueError, match="evenly spaced"):
        held_output(motion, np.array([0.0, 0.1, 0.3]))


def cancelled_wave() -> LearnedMotion:
    """An elbow whose goals follow a sine against its oscillator: it swings 16 degrees, its oscillator 40."""
    goal_times = np.arange(0.0, 6.0, 0.05)
    goals = 30.0 - 15.0 * np.cos(2 * np.pi * (goal_times + 0.075))
    elbow = JointModel("r_elbow", DiscretePart(30.0, goal_times, goals, 40.0, 10.0),
                       RhythmicPart(np.array([1.0]), np.array([0.0]), np.array([0.0]), np.array([[20.0]]), 10.0, 5.0))
    return LearnedMotion((elbow,), 2 * np.pi * 1.0, 6.0, 0.01, loop_start=0.0, loop_end=None)


def test_a_held_loop_swings_no_wider_than_its_last_cycle():
    # Goals held, the oscillator alone swung 40 degrees (-3..37) where the motion swung 16 (22..38)
    motion = cancelled_wave()
    t = np.arange(0.0, motion.duration, 0.01)
    played = rollout_motion(motion, t)[:, 0]
    last = played[-100:]
    late = held(motion)[:, 0]
    assert np.ptp(late) <= np.ptp(last) + 0.5, (np.ptp(late), np.ptp(last))
    assert np.ptp(late) > 0.9 * np.ptp(last)                                 # still waving
    assert last.min() - 1.0 <= late.min() and late.max() <= last.max() + 1.0


def test_a_steady_loop_is_held_as_it_is():
    from tests.test_upg_sections import wave_demo
    from core.optim import fit

    motion = fit(wave_demo(seconds=8.0, lower_at=6.0), "fast")
    assert motion.has_loop and motion.loop_end is not None
    shift, gain = held_cycle_trim(motion, motion.joint_names)
    assert np.all(np.abs(shift) < 1.0) and np.all(gain > 0.97), (shift, gain)
    none = LearnedMotion(motion.joints, motion.omega, motion.duration, motion.dt)
    assert [a.tolist() for a in held_cycle_trim(none, none.joint_names)] == [[0.0, 0.0], [1.0, 1.0]]


@pytest.mark.parametrize("learner", ["fast", "enac"])
def test_real_circle_drawn_once_and_a_half_is_held_inside_its_range(msr_dir, learner):
    # a09_s03_e03 (draw circle): the loop is the whole clip and ends with the arm coming down; held at
    # the end's posture, the right elbow swung -28..36 degrees after a circle drawn at 2..61 (51 % of
    # its range past it, fast learner)
    from core.optim.base import fit
    from core.optim.data import clip_trajectory
    from core.optim.metrics import held_excess

    clip = clip_trajectory(str(msr_dir / "a09_s03_e03_skeleton3D.txt"), "bioloid")
    motion = fit(clip, learner, seed=0)
    assert motion.has_loop
    beyond = held_excess(motion, clip)
    assert beyond["r_elbow"] < 15.0, beyond


def test_real_wave_lowered_inside_its_loop_is_held_raised(bandai_files):
    # dataset-2_wave-left-hand_normal_021: the loop runs to the clip's end, through the final lowering;
    # held, the left shoulder sat 60 % of its range below where the performer waved
    from core.optim.base import fit
    from core.optim.data import clip_trajectory

    path = next(p for p in bandai_files if p.name == "dataset-2_wave-left-hand_normal_021.bvh")
    clip = clip_trajectory(str(path), "bioloid")
    motion = fit(clip, "fast", seed=0)
    assert motion.has_loop
    late = held(motion)
    t = clip.times - clip.times[0]
    end = motion.duration if motion.loop_end is None else motion.loop_end
    span = (t >= motion.loop_start) & (t <= end)
    for name in ("l_shoulder_pitch", "l_shoulder_roll", "l_elbow"):
        k, j = clip.joints.index(name), motion.joint_names.index(name)
        y = clip.angles[:, k][clip.valid[:, k]]
        waved = np.median(clip.angles[span & clip.valid[:, k], k])
        assert abs(late[:, j].mean() - waved) < 0.1 * np.ptp(y), (name, late[:, j].mean(), waved)
