"""eNAC's offset picks each joint's discrete stiffness from the structure's grid, as the fast learner does."""

from __future__ import annotations

import numpy as np

from core.optim import fit
from core.optim.metrics import score_motion
from core.trajectory import JointTrajectory


def slow_and_quick_reach(seed: int = 0, fps: float = 15.0) -> JointTrajectory:
    """A shoulder drifting up over 2.5 s and an elbow snapping 60 degrees in 0.15 s, at once."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(5.0 * fps)) / fps
    x = np.clip((t - 1.0) / 2.5, 0, 1)
    shoulder = 10 + 80 * x * x * (3 - 2 * x)
    elbow = 20 + 60 * (t >= 1.5)
    angles = np.column_stack([shoulder, elbow]) + rng.normal(0, 0.3, (t.size, 2))
    return JointTrajectory(t, angles, ("r_shoulder_pitch", "r_elbow"), source="slow and quick")


def test_enac_gives_each_joint_its_own_stiffness_like_the_fast_learner():
    clip = slow_and_quick_reach()
    enac, fast = fit(clip, "enac"), fit(clip, "fast")
    b_enac = {j: enac.joint(j).discrete.b for j in clip.joints}
    b_fast = {j: fast.joint(j).discrete.b for j in clip.joints}
    assert b_enac == b_fast
    assert b_enac["r_elbow"] > b_enac["r_shoulder_pitch"]
    err = {s.joint: s.nrmse for s in score_motion(enac, clip)}
    err_fast = {s.joint: s.nrmse for s in score_motion(fast, clip)}
    for j in clip.joints:
        assert err[j] <= err_fast[j] + 0.5, (j, err[j], err_fast[j])
