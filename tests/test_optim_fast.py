"""The fast learner (compact structure, least squares), the learner interface and the registry."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from core.errors import CancelledError
from core.optim.base import ProgressInfo, default_settings, fit, get_learner, learners, LearnError
from core.optim.compact_fit import fit_all
from core.optim.data import clip_trajectory, prepare
from core.optim.fast import FastSettings
from core.optim.metrics import oscillator_part, rhythm_share, score_motion
from core.optim.synthetic import synthetic_motion, synthetic_trajectory
from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion
from core.upg.rollout import rollout_motion


def _matched_problem(freq_hz: float):
    motion = synthetic_motion(freq_hz, 6.0, 15.0)
    return motion, synthetic_trajectory(motion, fps=30.0)


def test_registry_has_every_learner_with_settings_dataclasses():
    assert set(learners()) == {"fast", "enac", "pso", "ica", "abc", "cmaes"}
    for name in learners():
        s = default_settings(name)
        assert dataclasses.is_dataclass(s) and s.dt > 0
    with pytest.raises(LearnError, match="unknown optimizer"):
        get_learner("sgd")


@pytest.mark.parametrize("freq_hz", [0.8, 1.0, 1.25])
def test_recovers_known_frequency_amplitude_and_shape(freq_hz):
    truth, traj = _matched_problem(freq_hz)
    motion = fit(traj, "fast")
    assert motion.omega / (2 * np.pi) == pytest.approx(freq_hz, rel=0.02)
    assert motion.has_loop and abs(motion.loop_start - truth.loop_start) < 0.4
    assert abs(motion.loop_end - truth.loop_end) < 0.5
    for joint, true_amp in zip(motion.joints, (15.0, 7.5)):
        first = list(joint.rhythmic.freq_ratio).index(1.0)
        assert joint.rhythmic.amplitudes[first].max() == pytest.approx(true_amp, rel=0.1)
        assert joint.discrete.goals.size <= 5          # rest, raise, lower: not a grid
    # a fit closer than the criterion's floor (1.5 % of the range) is not paid for
    assert all(s.nrmse < 2.5 for s in score_motion(motion, traj))


def test_linear_model_equals_the_rollout():
    """The least-squares columns are exact rollouts: each joint's fitted error is the rollout's."""
    _, traj = _matched_problem(1.0)
    s = FastSettings()
    problem = prepare(traj, s)
    motion = fit(traj, "fast")
    _, fits, _ = fit_all(problem, s)
    scores = {sc.joint: sc.nrmse for sc in score_motion(motion, traj)}
    for f in fits:
        assert f.nrmse == pytest.approx(scores[f.name], rel=1e-6, abs=1e-6)


def test_flat_trajectory_gives_a_constant_motion():
    times = np.arange(30) / 15.0
    traj = JointTrajectory(times=times, angles=np.column_stack([np.full(30, 42.0), np.full(30, -3.0)]),
                           joints=("a", "b"))
    motion = fit(traj, "fast")
    out = rollout_motion(motion, times)
    assert np.allclose(out, [42.0, -3.0], atol=1e-6)
    assert score_motion(motion, traj) == []


def test_lost_frames_are_ignored_for_training_and_scoring():
    _, traj = _matched_problem(1.0)
    angles = traj.angles.copy()
    angles[10:14] = np.nan
    angles[30, 0] = 500.0  # an invalid (flagged) glitch must not pull the fit
    valid = np.isfinite(angles)
    valid[30, 0] = False
    lossy = JointTrajectory(times=traj.times, angles=angles, joints=traj.joints, valid=valid)
    motion = fit(lossy, "fast")
    assert all(s.nrmse < 2.5 for s in score_motion(motion, lossy))


def test_cancel_stops_at_the_first_report():
    _, traj = _matched_problem(1.0)
    calls: list[ProgressInfo] = []

    def progress(info: ProgressInfo):
        calls.append(info)
        return False

    with pytest.raises(CancelledError):
        fit(traj, "fast", progress=progress)
    assert len(calls) == 1
    assert calls[0].learner == "fast" and calls[0].loss >= 0
    assert set(calls[0].frequencies_hz) <= set(traj.joints)


def test_reproducible_and_json_round_trip():
    _, traj = _matched_problem(1.0)
    a, b = fit(traj, "fast", seed=3), fit(traj, "fast", seed=3)
    for m in (a, b):
        m.meta.pop("train_time_s")
    assert a.to_json() == b.to_json()
    back = LearnedMotion.from_json(a.to_json())
    assert np.array_equal(rollout_motion(back, traj.times), rollout_motion(a, traj.times))


def test_fast_learner_on_real_clips(msr_dir):
    names = ["a01_s01_e01", "a02_s02_e02", "a11_s03_e01", "a05_s01_e02", "a16_s02_e01", "a20_s03_e03"]
    errors, goals = [], []
    for n in names:
        traj = clip_trajectory(msr_dir / f"{n}_skeleton3D.txt")
        motion = fit(traj, "fast")
        errors += [s.nrmse for s in score_motion(motion, traj)]
        goals.append(motion.joints[0].discrete.goals.size)
    assert len(errors) >= 20
    # compact: a few goals per clip (not one per 0.1 s), at a few percent of the range
    assert np.median(errors) <= 6.0
    assert max(goals) <= FastSettings().max_goals


def test_unlearnable_inputs_raise_learn_error_naming_the_source():
    one = JointTrajectory(times=np.zeros(1), angles=np.zeros((1, 1)), joints=("a",), source="clip.txt")
    with pytest.raises(LearnError, match="clip.txt.*2 frames"):
        fit(one, "fast")
    lost = JointTrajectory(times=np.arange(5) / 15.0, angles=np.full((5, 2), np.nan), joints=("a", "b"),
                           source="lost.txt")
    with pytest.raises(LearnError, match="lost.txt"):
        fit(lost, "fast")


def _smooth_offset_plus_wave(freq_hz: float, amplitude: float = 15.0, duration: float = 4.0):
    """A slow raise 20 -> 70 deg (half a cosine over the clip) plus a constant wave; the elbow follows."""
    times = np.arange(int(round(duration * 15)) + 1) / 15.0
    offset = 20.0 + 25.0 * (1.0 - np.cos(np.pi * times / duration))
    wave = amplitude * np.cos(2 * np.pi * freq_hz * times + 0.7)
    elbow_wave = 0.5 * amplitude * np.cos(2 * np.pi * freq_hz * times - 0.5)
    angles = np.column_stack([offset + wave, 10.0 + 0.3 * offset + elbow_wave])
    return JointTrajectory(times=times, angles=angles, joints=("r_shoulder_pitch", "r_elbow")), offset, wave


@pytest.mark.parametrize("freq_hz", [0.8, 1.0, 1.25])
def test_oscillators_carry_the_wave_over_a_smooth_offset(freq_hz):
    traj, offset, wave = _smooth_offset_plus_wave(freq_hz, duration=6.0)   # a slow drift under the loop
    motion = fit(traj, "fast")
    assert motion.omega / (2 * np.pi) == pytest.approx(freq_hz, rel=0.03)
    osc = oscillator_part(motion, traj.times)[:, motion.joint_names.index("r_shoulder_pitch")]
    # the oscillators' wave has the demonstration's amplitude (sqrt 2 * RMS of a sinusoid) ...
    assert np.sqrt(2 * np.mean(osc ** 2)) == pytest.approx(15.0, rel=0.10)
    # ... and carries the waving, while the whole stays accurate
    assert rhythm_share(traj.angles[:, 0], osc, traj.times) > 0.75   # (the loop starts once the wave is steady)
    assert all(s.nrmse < 3.0 for s in score_motion(motion, traj))


def test_each_learner_gets_the_same_structure():
    traj = synthetic_trajectory(synthetic_motion(1.0, 5.0), fps=30.0)
    fast = fit(traj, "fast")
    # the population learners at their own budget: with 120 rollouts their oscillators were no fit of
    # the wave, failed the posture test shared by every learner, and the motion rightly lost its loop
    cheap = {"enac": {"iterations": 5}, "pso": {}, "cmaes": {}}
    for name, overrides in cheap.items():
        settings = default_settings(name)
        for k, v in overrides.items():
            setattr(settings, k, v)
        other = fit(traj, name, settings)
        assert other.omega == fast.omega and other.loop_start == fast.loop_start and other.loop_end == fast.loop_end
        for a, b in zip(fast.joints, other.joints):
            np.testing.assert_array_equal(a.discrete.goal_times, b.discrete.goal_times)


def test_goal_changes_closer_than_a_motion_file_allows_are_merged():
    from core.optim.compact import merge_close_changes
    from core.upg.limits import MIN_KNOT_SPACING_S

    times = np.array([0.0, 0.004, 0.8, 1.5333333333333332, 1.5333333333333334, 2.0])
    ramps = np.array([0.0, 0.3, 0.9, 0.2, 0.1, 0.0])
    t, r = merge_close_changes(times, ramps)
    assert t.tolist() == [0.0, 0.8, 1.5333333333333334, 2.0]     # first stays at 0; the later of a pair stays
    assert np.all(np.diff(t) >= MIN_KNOT_SPACING_S)
    assert r[0] == 0.0 and np.all(r[:-1] <= np.diff(t))          # no ramp runs past the next change


MSR_FIRST = Path(__file__).resolve().parents[2] / "shared" / "data" / "msr_action3d" / "a01_s01_e01_skeleton3D.txt"


@pytest.mark.skipif(not MSR_FIRST.exists(), reason="needs ../shared/data/msr_action3d (real Kinect recordings)")
def test_the_first_msr_clip_learns_into_a_valid_motion_file():
    # the nudged goal changes of r_shoulder_pitch once landed 2e-16 s apart and the motion was refused
    motion = fit(clip_trajectory(str(MSR_FIRST)), "fast")
    again = LearnedMotion.from_json(motion.to_json())
    assert again.joint_names == motion.joint_names


def test_the_octave_below_is_judged_inside_the_loop_not_over_the_raise():
    """A slow component outside the waving (what a raise leaves) must not halve the clock."""
    from core.optim.structure import StructureSettings, octave_below

    t = np.arange(0.0, 4.0, 1 / 30)
    f = 1.8
    inside = t >= 1.5
    slow = np.where(inside, 0.0, np.sin(np.pi * f * t))            # at f / 2, only before the loop
    waves = np.column_stack([np.sin(2 * np.pi * f * t) * inside + 2.0 * slow,
                             0.5 * np.cos(2 * np.pi * f * t) * inside + 1.5 * slow])
    s = StructureSettings()
    omega = 2 * np.pi * f
    # over the whole clip the octave below explains more (it fits the slow part) ...
    assert octave_below(t, waves, omega, s) == pytest.approx(omega / 2, rel=0.05)
    # ... inside the loop it does not: the clock stays the waving's
    assert octave_below(t, waves, omega, s, inside.astype(float)) == omega
