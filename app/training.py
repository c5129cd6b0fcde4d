"""Training jobs the app runs in workers: one learner, or a comparison of several.

No Qt here: these functions take the worker's ``progress`` callable (returns
False once cancelled) and return plain results, so they are testable alone.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from core.errors import UPGError
from core.io.library import Motion
from core.robot import RobotProfile
from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion


class TrainingError(UPGError):
    """A motion cannot be trained (no recording, no angles)."""


@dataclass
class TrainResult:
    """One finished training run."""

    optimizer: str
    motion: LearnedMotion
    scores: list              # core.optim.metrics.JointScore, one per scored joint
    seconds: float
    metrics: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ComparisonRow:
    """One line of the Table-1-style comparison (percentages as in metrics.md)."""

    optimizer: str
    convergence_pct: float
    mean_nrmse: float
    median_nrmse: float
    seconds: float
    n_trajectories: int


def robot_trajectory(motion: Motion, profile: RobotProfile) -> JointTrajectory:
    """The robot joint angles (degrees, (n_frames, n_joints)) a motion is trained on.

    :func:`core.io.library.transfer.robot_angles` (stored robot angles, else
    the recording through the arm chains, else the human angles retargeted);
    a motion with none of them raises :class:`TrainingError`.
    """
    from core.io.library.transfer import robot_angles

    trajectory = robot_angles(motion, profile)
    if trajectory is None:
        raise TrainingError(f"motion {motion.name!r} has no recording or joint angles to learn from")
    return trajectory


def settings_to_dict(settings: Any) -> dict:
    return dataclasses.asdict(settings)


def train(trajectory: JointTrajectory, optimizer: str, settings: Any, seed: int,
          progress: Callable[[Any], bool], profile_name: str = "") -> TrainResult:
    """Fit one learner and score the rollout against the demonstration."""
    from core.optim.base import fit
    from core.optim.metrics import score_motion

    t0 = time.perf_counter()
    learned = fit(trajectory, optimizer, settings, progress=progress, seed=seed)
    seconds = time.perf_counter() - t0
    scores = score_motion(learned, trajectory)
    metrics = {
        "nrmse_mean": float(sum(s.nrmse for s in scores) / len(scores)) if scores else None,
        "converged_share": float(sum(s.converged for s in scores) / len(scores)) if scores else None,
        "train_time_s": seconds,
        **{f"nrmse_{s.joint}": float(s.nrmse) for s in scores},
    }
    learned.meta["robot_profile"] = profile_name
    learned.meta["metrics"] = metrics
    return TrainResult(optimizer, learned, scores, seconds, metrics)


def compare(trajectory: JointTrajectory, methods: dict[str, Any], seed: int,
            progress: Callable[[Any], bool], on_row: Callable[[ComparisonRow], None]) -> list[ComparisonRow]:
    """Train each method in turn on the same trajectory; ``on_row`` gets each row as it is done.

    Returns
    -------
    list of ComparisonRow
        In the order of ``methods``.
    """
    from core.errors import CancelledError
    from core.optim.metrics import summarize

    rows = []
    for name, settings in methods.items():
        result = train(trajectory, name, settings, seed, progress)
        if progress(None) is False:  # cancelled between methods
            raise CancelledError("comparison cancelled")
        s = summarize([sc.nrmse for sc in result.scores], [result.seconds])
        row = ComparisonRow(name, s["convergence_rate"], s["mean_nrmse"], s["median_nrmse"], result.seconds,
                            s["n_trajectories"])
        rows.append(row)
        on_row(row)
    return rows


def train_demo(profile: RobotProfile, settings: Any, seconds: float, progress: Callable[[Any], bool],
               name: str = "demo drumming") -> tuple[Motion, TrainResult]:
    """The built-in demo motion: the demo performer's drumming, angles, retargeting, training."""
    from core.capture.pipeline import clip_to_angles, clip_to_robot
    from core.demo import DemoPerformer

    clip = DemoPerformer(seed=0, seconds=seconds).clip()
    human = clip_to_angles(clip)
    robot = clip_to_robot(clip, profile)
    result = train(robot, "fast", settings, 0, progress, profile.name)
    motion = Motion.from_model(name, result.motion, {"human": human, "robot": robot}, clip)
    motion.tags = ["demo"]
    motion.robot_profile = profile.name
    motion.metrics = {k: v for k, v in result.metrics.items() if v is not None}
    return motion, result
