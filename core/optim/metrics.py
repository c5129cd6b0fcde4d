"""Learning metrics exactly as ``docs/metrics.md`` (shared) defines them.

* rollout: the learned model integrated forward from its initial state
  (:func:`core.upg.rollout.rollout_motion`), sampled at the clip's times;
* NRMSE% = 100 * RMSE(rollout - demonstration) / range(demonstration), over
  the valid samples of the joint only;
* converged: NRMSE% <= 5; convergence rate: share of scored trajectories that
  converged (%); mean and median NRMSE% over scored trajectories.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion

CONVERGED_NRMSE = 5.0


def nrmse_percent(prediction: np.ndarray, target: np.ndarray, valid: np.ndarray | None = None) -> float:
    """100 * RMSE / range of the target, over valid samples.

    Parameters
    ----------
    prediction, target : ndarray, shape (n,)
    valid : ndarray of bool, shape (n,), optional

    Returns
    -------
    float
        NaN if fewer than 1 valid sample; ``inf`` if the target range is 0 and the error is not.
    """
    prediction = np.asarray(prediction, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if valid is None:
        valid = np.isfinite(target)
    valid = np.asarray(valid, dtype=bool)
    if not valid.any():
        return float("nan")
    t, p = target[valid], prediction[valid]
    rmse = float(np.sqrt(np.mean((p - t) ** 2)))
    rng = float(t.max() - t.min())
    if rng == 0.0:
        return 0.0 if rmse == 0.0 else float("inf")
    return 100.0 * rmse / rng


@dataclass
class JointScore:
    """One scored trajectory (joint of a clip)."""

    joint: str
    nrmse: float
    range_deg: float

    @property
    def converged(self) -> bool:
        return bool(self.nrmse <= CONVERGED_NRMSE)


def score_motion(motion: LearnedMotion, trajectories: JointTrajectory, min_range_deg: float = 10.0,
                 ) -> list[JointScore]:
    """Roll the motion out and score each moving joint of the demonstration.

    Parameters
    ----------
    motion : LearnedMotion
    trajectories : JointTrajectory
        The demonstration, shape (n_frames, n_joints), degrees.
    min_range_deg : float
        Joints whose valid samples span less are not scored.

    Returns
    -------
    list of JointScore
        One per scored joint; a scored joint missing from the motion gets NRMSE inf.
    """
    from core.upg.rollout import rollout_motion

    times = trajectories.times - trajectories.times[0]
    out = rollout_motion(motion, times, motion.dt)
    names = motion.joint_names
    scores = []
    for k, name in enumerate(trajectories.joints):
        valid = trajectories.valid[:, k] & np.isfinite(trajectories.angles[:, k])
        if valid.sum() < 2:
            continue
        target = trajectories.angles[:, k]
        rng = float(target[valid].max() - target[valid].min())
        if rng < min_range_deg:
            continue
        if name not in names:
            scores.append(JointScore(name, float("inf"), rng))
            continue
        scores.append(JointScore(name, nrmse_percent(out[:, names.index(name)], target, valid), rng))
    return scores


def summarize(nrmse: list[float] | np.ndarray, train_times_s: list[float] | np.ndarray) -> dict:
    """Table 1 figures from per-trajectory NRMSE% and per-clip training times.

    Parameters
    ----------
    nrmse : sequence of float, length n_trajectories
    train_times_s : sequence of float, length n_clips

    Returns
    -------
    dict
        ``n_trajectories``, ``convergence_rate`` (%), ``mean_nrmse``, ``median_nrmse`` (%),
        ``train_time_median_s``, ``train_time_total_s``.
    """
    e = np.asarray(nrmse, dtype=np.float64)
    t = np.asarray(train_times_s, dtype=np.float64)
    n = int(e.size)
    return {
        "n_trajectories": n,
        "convergence_rate": float(100.0 * np.mean(e <= CONVERGED_NRMSE)) if n else float("nan"),
        "mean_nrmse": float(np.mean(e)) if n else float("nan"),
        "median_nrmse": float(np.median(e)) if n else float("nan"),
        "train_time_median_s": float(np.median(t)) if t.size else float("nan"),
        "train_time_total_s": float(np.sum(t)),
    }
