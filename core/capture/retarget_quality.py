"""How well robot joint targets follow the person: artefact frames, jumps and direction error.

Used by ``python -m core bench capture`` on the targets of the product's own
path (:func:`core.capture.retarget.clips_to_robot`, any method), measured
against the person's arms in the recording itself:

* an **artefact frame** is one where some robot arm joint is commanded faster
  than ``servo_max_dps`` while the person's upper arm and forearm that drive
  it turn slower than half of that: the robot would lurch (or, behind the
  velocity clamp, lag and swing wrong) while the person barely moves;
* the **largest one-frame jump** of any arm joint between two valid frames;
* the **direction error**: the angle between the robot's upper arm (and
  forearm) and the person's, in the torso frame, over frames where every arm
  joint is inside its limits (at a limit the robot cannot follow, whatever the
  method).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from core.capture.chain import arm_directions, direction_error_deg, limb_turn
from core.robot import RobotProfile
from core.robot_chain import LIMIT_TOLERANCE_DEG
from core.skeleton import SkeletonClip
from core.trajectory import JointTrajectory

#: An AX-12A's no-load speed, degrees per second (the default of ``--servo-max-dps``).
AX12A_NO_LOAD_DPS = 354.0


@dataclass
class RetargetQuality:
    """Figures of one set of clips (see the module docstring)."""

    clips: int = 0
    frames: int = 0
    artefact_frames: int = 0
    clips_with_artefacts: int = 0
    max_jump_deg: float = 0.0
    errors_deg: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def direction_error_median_deg(self) -> float:
        e = np.concatenate(self.errors_deg) if self.errors_deg else np.zeros(0)
        return float(np.median(e)) if len(e) else float("nan")

    @property
    def direction_error_p95_deg(self) -> float:
        e = np.concatenate(self.errors_deg) if self.errors_deg else np.zeros(0)
        return float(np.percentile(e, 95)) if len(e) else float("nan")

    def as_dict(self) -> dict:
        """The JSON fields of ``bench capture --json`` for a folder (``path`` added by the caller)."""
        return {"clips": self.clips, "frames": self.frames, "artefact_frames": self.artefact_frames,
                "clips_with_artefacts": self.clips_with_artefacts, "max_jump_deg": round(self.max_jump_deg, 3),
                "direction_error_median_deg": round(self.direction_error_median_deg, 3),
                "direction_error_p95_deg": round(self.direction_error_p95_deg, 3)}


def retarget_quality(clips: Sequence[SkeletonClip], robots: Sequence[JointTrajectory], profile: RobotProfile,
                     servo_max_dps: float = AX12A_NO_LOAD_DPS) -> RetargetQuality:
    """Measure robot targets against the recordings they came from.

    Parameters
    ----------
    clips : sequence of SkeletonClip
    robots : sequence of JointTrajectory
        The targets of each clip, columns ``profile.joint_names``.
    profile : RobotProfile
        With ``[retarget]`` arms (their chains give the robot's arm directions).
    servo_max_dps : float
        Servo speed above which a joint command is an artefact (if the person is slow).

    Returns
    -------
    RetargetQuality
    """
    arms = profile.arm_chains()
    if not arms:
        raise ValueError(f"profile {profile.name!r} has no [retarget] arms to measure")
    out = RetargetQuality()
    for clip, robot in zip(clips, robots):
        out.clips += 1
        out.frames += clip.n_frames
        if clip.n_frames < 2:
            continue
        directions = arm_directions(clip.positions, clip.joint_set)
        dt = np.diff(clip.times)
        dt = np.where(dt > 0, dt, np.nan)
        artefact = np.zeros(clip.n_frames - 1, dtype=bool)
        for arm in arms:
            up, fore = arm.person_directions(directions)
            cols = list(arm.columns)
            q = robot.angles[:, cols]
            ok = robot.valid[:, cols].all(axis=1) & np.isfinite(q).all(axis=1)
            step = np.abs(np.diff(q, axis=0)).max(axis=1)
            pair = ok[1:] & ok[:-1]
            step = np.where(pair, step, 0.0)
            out.max_jump_deg = max(out.max_jump_deg, float(step.max(initial=0.0)))
            person_dps = np.degrees(limb_turn(up, fore)[1:]) / dt
            with np.errstate(invalid="ignore"):
                artefact |= pair & (step / dt > servo_max_dps) & (person_dps < 0.5 * servo_max_dps)
            lo, hi = arm.chain.min_deg + LIMIT_TOLERANCE_DEG, arm.chain.max_deg - LIMIT_TOLERANCE_DEG
            with np.errstate(invalid="ignore"):
                inside = ok & ((q > lo) & (q < hi)).all(axis=1)
            robot_up, robot_fore = arm.chain.forward(np.where(inside[:, None], q, 0.0))
            for robot_dir, person_dir in ((robot_up, up), (robot_fore, fore)):
                e = direction_error_deg(robot_dir, person_dir)[inside]
                out.errors_deg.append(e[np.isfinite(e)])
        n_bad = int(artefact.sum())
        out.artefact_frames += n_bad
        out.clips_with_artefacts += n_bad > 0
    return out
