"""Synthetic demonstrations with known UPG parameters (for tests and for trying learners).

:func:`synthetic_motion` is a two-joint motion shaped like the MSR clips: rest,
raise, wave at ``freq_hz``, lower; :func:`synthetic_trajectory` rolls it out at
a frame rate, so a learner's result can be compared with the true parameters.
"""

from __future__ import annotations

import numpy as np

from core.trajectory import JointTrajectory
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart


def synthetic_motion(freq_hz: float = 1.0, duration: float = 4.0, amplitude: float = 15.0,
                     goal_times: np.ndarray | None = None, amp_times: np.ndarray | None = None) -> LearnedMotion:
    """Two joints: ``r_shoulder_pitch`` raises 0 -> 80 deg, waves, lowers to 20; ``r_elbow`` follows.

    Parameters
    ----------
    freq_hz : float
        Wave frequency (both joints; the elbow at half amplitude, another phase).
    duration : float
        Seconds.
    amplitude : float
        Shoulder wave amplitude (degrees).
    goal_times, amp_times : ndarray, optional
        Schedule knots (default 0.5 s and 1.0 s apart); a learner whose layout
        uses the same knots can represent the motion exactly.
    """
    gt = np.arange(0.0, duration, 0.5) if goal_times is None else np.asarray(goal_times, float)
    at = np.arange(0.0, duration, 1.0) if amp_times is None else np.asarray(amp_times, float)
    raised = (gt > 0) & (gt < 0.75 * duration)
    shoulder_goals = np.where(raised, 80.0, np.where(gt == 0, 0.0, 20.0))
    elbow_goals = np.where(raised, 50.0, np.where(gt == 0, 10.0, 30.0))
    on = np.where((at > 0) & (at < 0.75 * duration), 1.0, 0.2)
    shoulder = JointModel("r_shoulder_pitch", DiscretePart(0.0, gt, shoulder_goals, 20.0, 10.0),
                          RhythmicPart(np.array([1.0]), np.array([0.4]), at, amplitude * on[None, :], 10.0, 5.0))
    elbow = JointModel("r_elbow", DiscretePart(10.0, gt, elbow_goals, 20.0, 10.0),
                       RhythmicPart(np.array([1.0]), np.array([-1.2]), at, 0.5 * amplitude * on[None, :], 10.0, 5.0))
    return LearnedMotion((shoulder, elbow), omega=2 * np.pi * freq_hz, duration=duration, dt=0.01)


def synthetic_trajectory(motion: LearnedMotion | None = None, fps: float = 15.0,
                         noise_deg: float = 0.0, seed: int = 0) -> JointTrajectory:
    """The motion rolled out at ``fps`` (plus optional Gaussian noise), shape (n_frames, n_joints)."""
    from core.upg.rollout import rollout_motion

    motion = motion if motion is not None else synthetic_motion()
    times = np.arange(int(round(motion.duration * fps)) + 1) / fps
    angles = rollout_motion(motion, times)
    if noise_deg:
        angles = angles + np.random.default_rng(seed).normal(0.0, noise_deg, angles.shape)
    return JointTrajectory(times=times, angles=angles, joints=motion.joint_names, source="synthetic")
