"""The preview's built-in demo motion: the Bioloid's arm wave, or a sweep of every joint of another robot.

Split from :mod:`core.io.mujoco_preview` (physics and rendering): what ``render demo`` and
the preview's self-test move, as a function of time, for any robot profile.
"""

from __future__ import annotations

import math

import numpy as np

from core.robot import RobotProfile

#: The joints the built-in arm wave moves (the Bioloid's names); it needs the right arm's three.
WAVE_JOINTS: tuple[str, ...] = ("r_shoulder_pitch", "r_shoulder_roll", "r_elbow", "l_shoulder_pitch", "l_elbow")
#: The generic demo (a robot without the wave's arm joints): each joint swings out from rest
#: and back at this rate (Hz), over at most this many degrees, one joint after another.
SWEEP_HZ = 0.5
SWEEP_MAX_DEG = 45.0


def demo_has_wave(profile: RobotProfile) -> bool:
    """True if the profile has the joints of the arm wave (the right arm's three of :data:`WAVE_JOINTS`)."""
    return all(name in profile.joint_names for name in WAVE_JOINTS[:3])


def demo_description(profile: RobotProfile) -> str:
    """What :func:`demo_wave_deg` does with this profile, in a sentence."""
    if demo_has_wave(profile):
        return "the arm wave (" + ", ".join(n for n in WAVE_JOINTS if n in profile.joint_names) + ")"
    return (f"robot {profile.name!r} has none of the Bioloid arm wave's joints ({', '.join(WAVE_JOINTS[:3])}), "
            f"so the demo swings each of its {len(profile.joints)} joints out from rest and back in turn")


def demo_wave_deg(profile: RobotProfile, t: float) -> np.ndarray:
    """The built-in demo at time ``t`` (s): shape (n_joints,), degrees.

    With the wave's joints (:func:`demo_has_wave`, the Bioloid) the right arm
    rises to the side with the forearm up and waves it; the left arm swings
    gently forward and back; everything eases in from the rest pose over the
    first second so playback starts without a jump. Another robot gets
    :func:`demo_sweep_deg`, which moves every joint of its profile.
    """
    if not demo_has_wave(profile):
        return demo_sweep_deg(profile, t)
    ease = 0.5 - 0.5 * math.cos(math.pi * min(max(t, 0.0), 1.0))
    pose = profile.rest_deg.copy()
    names = profile.joint_names
    # Arm forward (pitch 90) then out to the side (roll): the elbow then flexes upward.
    wave = {
        "r_shoulder_pitch": 90.0 * ease,
        "r_shoulder_roll": 70.0 * ease,
        "r_elbow": ease * (70.0 + 30.0 * math.sin(2 * math.pi * 1.2 * t)),
        "l_shoulder_pitch": ease * 25.0 * math.sin(2 * math.pi * 0.5 * t),
        "l_elbow": ease * 20.0,
    }
    for name, value in wave.items():
        if name in names:
            pose[names.index(name)] = value
    return np.clip(pose, profile.min_deg, profile.max_deg)


def demo_sweep_deg(profile: RobotProfile, t: float) -> np.ndarray:
    """A demo for any profile at time ``t`` (s): shape (n_joints,), degrees.

    Each joint swings from its rest angle towards the farther of its limits
    (half way, at most :data:`SWEEP_MAX_DEG` and slow enough for its
    ``max_speed_dps``) and back, as ``0.5 - 0.5 cos`` at :data:`SWEEP_HZ`, so it
    starts from rest without a jump; the joints start one after another within
    the first second.
    """
    rest, lo, hi = profile.rest_deg, profile.min_deg, profile.max_deg
    n = len(rest)
    up, down = hi - rest, rest - lo
    span = np.where(up >= down, up, -down)
    speed_cap = 0.8 * profile.max_speed_dps / (math.pi * SWEEP_HZ)   # peak speed of the swing = pi f A
    amplitude = np.sign(span) * np.minimum.reduce([0.5 * np.abs(span), np.full(n, SWEEP_MAX_DEG), speed_cap])
    delay = np.arange(n) * min(0.25, 1.0 / max(n, 1))
    phase = 2 * math.pi * SWEEP_HZ * np.maximum(t - delay, 0.0)
    return np.clip(rest + amplitude * (0.5 - 0.5 * np.cos(phase)), lo, hi)
