"""Training problems from joint trajectories, and scored trajectories from clips.

Lost frames and invalid samples: a joint is trained and scored on its valid
samples only (``JointTrajectory.valid``); the rollout still runs over the whole
clip from t = 0, and is compared at the valid sample times. A joint with fewer
than 2 valid samples is left out of the motion (it holds the robot's rest
pose); a joint whose valid samples span less than ``min_range_deg`` is modelled
as a constant goal and is not scored (metrics.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.trajectory import JointTrajectory


@dataclass
class JointTarget:
    """One joint's demonstration.

    Attributes
    ----------
    name : str
    values : ndarray, shape (n_frames,)
        Degrees; meaningless where ``valid`` is False.
    valid : ndarray of bool, shape (n_frames,)
    range_deg : float
        max - min of the valid samples.
    scored : bool
        ``range_deg >= min_range_deg``: this joint is learned and counted in the metrics.
    """

    name: str
    values: np.ndarray
    valid: np.ndarray
    range_deg: float
    scored: bool


@dataclass
class Problem:
    """What a learner needs: sample times (motion time, from 0) and the joints.

    Attributes
    ----------
    times : ndarray, shape (n_frames,)
        Seconds from the clip's first frame.
    duration : float
        Motion length (s), at least one integration step.
    joints : list of JointTarget
        Joints with at least 2 valid samples, in trajectory order.
    """

    times: np.ndarray
    duration: float
    joints: list[JointTarget]
    settings: object

    @property
    def scored(self) -> list[JointTarget]:
        return [j for j in self.joints if j.scored]


#: Longest demonstration a motion is learned from (s). The structure search holds every candidate
#: goal change's response at every (30 Hz) sample, so its memory grows with the square of the
#: length: 60 s took 0.7 GB, 120 s 1.9 GB (a 5-minute take would need about 11 GB). A motion is a
#: wave or a bow, not a whole performance: a longer take is refused, saying how to learn a part of it.
MAX_LEARN_SECONDS = 120.0


def prepare(trajectories: JointTrajectory, settings) -> Problem:
    """Split a trajectory into per-joint targets (valid samples only).

    Parameters
    ----------
    trajectories : JointTrajectory
        Shape (n_frames, n_joints), degrees.
    settings : LearnerSettings

    Returns
    -------
    Problem

    Raises
    ------
    LearnError
        Fewer than 2 frames, longer than :data:`MAX_LEARN_SECONDS`, or no joint with 2 valid samples.
    """
    from core.optim.base import LearnError

    if trajectories.n_frames < 2:
        raise LearnError(f"{trajectories.source or 'trajectory'}: needs at least 2 frames, has {trajectories.n_frames}")
    times = trajectories.times - trajectories.times[0]
    if times[-1] > MAX_LEARN_SECONDS:
        raise LearnError(f"{trajectories.source or 'trajectory'}: {times[-1]:.0f} s is longer than the "
                         f"{MAX_LEARN_SECONDS:.0f} s a motion is learned from (memory grows with the square of "
                         "the length); learn a shorter part: record a shorter take, or write its angles with "
                         "`python -m core angles INPUT -o take.csv`, keep the rows of the motion and train take.csv")
    joints = []
    for k, name in enumerate(trajectories.joints):
        values = trajectories.angles[:, k].astype(np.float64)
        valid = trajectories.valid[:, k] & np.isfinite(values)
        if valid.sum() < 2:
            continue
        v = values[valid]
        rng = float(v.max() - v.min())
        joints.append(JointTarget(name, np.where(valid, values, 0.0), valid, rng, rng >= settings.min_range_deg))
    if not joints:
        raise LearnError(f"{trajectories.source or 'trajectory'}: no joint has 2 valid samples")
    return Problem(times=times, duration=max(float(times[-1]), settings.dt), joints=joints, settings=settings)


def clip_trajectory(path: str | Path, robot: str = "bioloid") -> JointTrajectory:
    """Robot joint trajectories (degrees) of one skeleton file.

    Uses ``core.capture.pipeline.clip_to_robot`` (angles, glitch repair and
    retargeting); the file is read with ``core.io.formats.load_skeleton`` where
    that module exists, else as an MSR text file.

    Parameters
    ----------
    path : str or Path
    robot : str
        Robot profile name.

    Returns
    -------
    JointTrajectory
        Columns in the profile's joint order.
    """
    from core.robot import load_profile

    clip = load_skeleton_file(path)
    profile = load_profile(robot)
    from core.capture.pipeline import clip_to_robot

    return clip_to_robot(clip, profile)


def load_skeleton_file(path: str | Path, joint_map: dict[str, str] | None = None, up: str = "auto"):
    """A SkeletonClip from a file: ``core.io.formats.load_skeleton`` if present, else ``read_msr``.

    ``joint_map`` and ``up`` are passed on (BVH rigs; see ``load_skeleton``).
    """
    try:
        from core.io.formats import load_skeleton
    except ModuleNotFoundError:
        from core.io.msr import read_msr

        return read_msr(path)
    return load_skeleton(path, joint_map=joint_map, up=up)
