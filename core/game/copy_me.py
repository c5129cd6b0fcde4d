"""Copy me: how well the player's retargeted angles match a motion after time alignment (0-100).

The robot performs a library motion; the player imitates it. The player's take
goes through the product's own capture path (:func:`core.capture.pipeline.clip_to_robot`:
angles, repair, smoothing, retargeting to the robot's joints), so the player
is compared with the robot in the robot's own joint space. The two are aligned
in time by dynamic time warping (``dtaidistance``, a well-kept C implementation;
a Sakoe-Chiba band of :data:`BAND` of the longer sequence), so a player who is
a little late or slow is not punished for timing, only for shape.

Per joint the score is ``100 * max(0, 1 - rms / SCALE_DEG)`` of the aligned
error; the total is the mean over the joints that move (range >= :data:`MOVING_DEG`
in the motion or in the take: moving the wrong arm costs points too).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field

import numpy as np

from core.errors import UPGError
from core.trajectory import JointTrajectory

#: Aligned RMS error (degrees) that scores 0 for a joint.
SCALE_DEG = 40.0
#: A joint "moves" when its range over the motion or the take is at least this (degrees).
MOVING_DEG = 8.0
#: DTW band as a share of the longer sequence.
BAND = 0.3
#: Samples per second both sequences are resampled to before alignment.
ALIGN_HZ = 15.0
#: Entries kept in a high-score table.
HIGH_SCORES = 10


class CopyError(UPGError, ValueError):
    """Nothing to compare (no common joints, an empty take, a motion with no reference)."""


@dataclass(frozen=True)
class CopyScore:
    """The score of one imitation.

    Attributes
    ----------
    total : float
        0-100.
    per_joint : dict of str to float
        0-100 per moving joint.
    error_deg : dict of str to float
        Aligned RMS error per moving joint (degrees).
    """

    total: float
    per_joint: dict[str, float]
    error_deg: dict[str, float]


def _resampled(traj: JointTrajectory, joints: list[str]) -> np.ndarray:
    """Columns ``joints`` at :data:`ALIGN_HZ`, invalid samples interpolated, shape (n, len(joints))."""
    t = traj.times - traj.times[0]
    n = max(2, int(round(t[-1] * ALIGN_HZ)) + 1) if t.size > 1 else 2
    grid = np.linspace(0.0, t[-1] if t.size > 1 else 0.0, n)
    out = np.empty((n, len(joints)))
    for k, j in enumerate(joints):
        c = traj.joints.index(j)
        ok = traj.valid[:, c] & np.isfinite(traj.angles[:, c])
        out[:, k] = np.interp(grid, t[ok], traj.angles[ok, c]) if ok.any() else 0.0
    return out


def score_take(reference: JointTrajectory, take: JointTrajectory, open_end: bool = False) -> CopyScore:
    """Score a player's take (robot joint angles) against the reference motion.

    Parameters
    ----------
    reference, take : JointTrajectory
        Robot joint angles (degrees), any lengths and rates.
    open_end : bool
        Compare with only as much of the reference as the take's duration (a live score mid-round).

    Raises
    ------
    CopyError
        No joint in common or fewer than 2 samples in either.
    """
    from dtaidistance import dtw_ndim

    joints = [j for j in reference.joints if j in take.joints]
    if not joints:
        raise CopyError("the take and the motion have no joint in common")
    if reference.n_frames < 2 or take.n_frames < 2:
        raise CopyError("the take or the motion has fewer than 2 samples")
    if open_end:
        keep = reference.times <= reference.times[0] + max(take.times[-1] - take.times[0], 0.2)
        keep[:2] = True
        reference = JointTrajectory(reference.times[keep], reference.angles[keep], reference.joints,
                                    valid=reference.valid[keep])
    ref = _resampled(reference, joints)
    got = _resampled(take, joints)
    moving = [k for k in range(len(joints))
              if np.ptp(ref[:, k]) >= MOVING_DEG or np.ptp(got[:, k]) >= MOVING_DEG]
    if not moving:
        return CopyScore(100.0, {}, {})
    a = np.ascontiguousarray(ref[:, moving], dtype=np.double)
    b = np.ascontiguousarray(got[:, moving], dtype=np.double)
    window = max(2, int(BAND * max(len(a), len(b))) + abs(len(a) - len(b)))
    path = np.array(dtw_ndim.warping_path(a, b, window=window))
    diff = a[path[:, 0]] - b[path[:, 1]]
    rms = np.sqrt(np.mean(diff ** 2, axis=0))
    names = [joints[k] for k in moving]
    per_joint = {n: float(100.0 * max(0.0, 1.0 - e / SCALE_DEG)) for n, e in zip(names, rms)}
    return CopyScore(float(np.mean(list(per_joint.values()))), per_joint, dict(zip(names, rms.tolist())))


def motion_reference(motion, profile) -> JointTrajectory:
    """What the robot performs for a library motion: its stored robot trajectory, else its model rolled out.

    Raises
    ------
    CopyError
        The motion has neither.
    """
    robot = motion.trajectories.get("robot")
    if robot is not None:
        return robot
    if motion.model is not None:
        from core.upg.rollout import rollout_motion

        times = np.arange(0.0, motion.model.duration, 1.0 / ALIGN_HZ)
        angles = np.asarray(rollout_motion(motion.model, times))
        return JointTrajectory(times, angles, tuple(motion.model.joint_names))
    if motion.recording is not None:
        from core.capture.pipeline import clip_to_robot

        return clip_to_robot(motion.recording, profile)
    raise CopyError(f"motion {motion.name!r} has no robot trajectory, model or recording to copy")


@dataclass
class CopyRound:
    """A round of N motions: one score each and the total (sum)."""

    motions: list[str]
    scores: list[CopyScore] = field(default_factory=list)

    @property
    def done(self) -> bool:
        return len(self.scores) >= len(self.motions)

    @property
    def current(self) -> str | None:
        return None if self.done else self.motions[len(self.scores)]

    @property
    def total(self) -> float:
        return float(sum(s.total for s in self.scores))

    def add(self, score: CopyScore) -> None:
        if self.done:
            raise CopyError("the round is over")
        self.scores.append(score)


def add_high_score(table: list[dict], player: str, total: float, motions: int,
                   when: str | None = None) -> list[dict]:
    """The table with this result inserted, best first, at most :data:`HIGH_SCORES` entries.

    Entries are ``{"player": str, "total": float, "motions": int, "date": ISO str}``;
    malformed entries of a stored table are dropped, never raised.
    """
    when = when or _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    clean = [e for e in table if isinstance(e, dict) and isinstance(e.get("player"), str)
             and isinstance(e.get("total"), (int, float)) and not isinstance(e.get("total"), bool)
             and np.isfinite(e["total"]) and isinstance(e.get("motions"), int)]
    clean.append({"player": player, "total": float(total), "motions": int(motions), "date": when})
    clean.sort(key=lambda e: -e["total"])
    return clean[:HIGH_SCORES]
