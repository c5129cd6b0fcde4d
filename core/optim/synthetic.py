"""Synthetic demonstrations with known UPG parameters (for tests and for trying learners).

:func:`synthetic_motion` is a two-joint motion shaped like the MSR clips: rest,
raise, wave at ``freq_hz``, lower, in the compact structure every learner uses; :func:`synthetic_trajectory` rolls it out at
a frame rate, so a learner's result can be compared with the true parameters.
"""

from __future__ import annotations

import numpy as np

from core.trajectory import JointTrajectory
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart


def synthetic_motion(freq_hz: float = 1.0, duration: float = 4.0, amplitude: float = 15.0) -> LearnedMotion:
    """Two joints in the compact structure: ``r_shoulder_pitch`` raises 0 -> 80 deg, waves, lowers to 20.

    The raise is a 0.5 s ramp from 0.3 s, the loop runs from 0.9 s to three
    quarters of the duration at ``freq_hz`` (the shoulder at ``amplitude``
    with a second harmonic at a quarter of it, the elbow at half, another
    phase), then a 0.6 s ramp lowers the arm: a learner's result can be
    compared with the true parameters.
    """
    end = 0.75 * duration
    gt = np.array([0.0, 0.3, end])
    ramps = np.array([0.0, 0.5, 0.6])
    amp_times = np.array([0.0, 0.9, end])
    on = np.array([0.0, 1.0, 0.0])
    shoulder = JointModel("r_shoulder_pitch", DiscretePart(0.0, gt, np.array([0.0, 80.0, 20.0]), 20.0, 10.0, ramps),
                          RhythmicPart(np.array([1.0, 2.0]), np.array([0.4, -1.0]), amp_times,
                                       np.array([amplitude, 0.25 * amplitude])[:, None] * on[None, :], 10.0, 5.0))
    elbow = JointModel("r_elbow", DiscretePart(10.0, gt, np.array([10.0, 50.0, 30.0]), 20.0, 10.0, ramps),
                       RhythmicPart(np.array([1.0]), np.array([-1.2]), amp_times, 0.5 * amplitude * on[None, :],
                                    10.0, 5.0))
    return LearnedMotion((shoulder, elbow), omega=2 * np.pi * freq_hz, duration=duration, dt=0.01,
                         loop_start=0.9, loop_end=end)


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
