"""Joint-angle trajectories: the common currency between capture, learning and playback."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class JointTrajectory:
    """Angles of named joints over time.

    Used for human angles (``left_shoulder_pitch`` ...) and robot joint targets
    (``r_shoulder_pitch`` ...) alike.

    Attributes
    ----------
    times : ndarray, shape (n_frames,)
        Seconds, strictly increasing.
    angles : ndarray, shape (n_frames, n_joints)
        Degrees. NaN where not valid.
    joints : tuple of str, length n_joints
        Joint (column) names.
    valid : ndarray of bool, shape (n_frames, n_joints)
        False for lost frames and angles the skeleton cannot give.
    repaired : ndarray of bool, shape (n_frames, n_joints)
        True where a value was filled in (glitch repair, gap interpolation).
    source : str
        Where the data came from, for messages.
    """

    times: np.ndarray
    angles: np.ndarray
    joints: tuple[str, ...]
    valid: np.ndarray | None = None
    repaired: np.ndarray | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64)
        self.angles = np.asarray(self.angles, dtype=np.float64)
        self.joints = tuple(self.joints)
        n, j = self.times.shape[0], len(self.joints)
        if self.angles.shape != (n, j):
            raise ValueError(f"angles must have shape ({n}, {j}), got {self.angles.shape}")
        if self.valid is None:
            self.valid = np.isfinite(self.angles)
        self.valid = np.asarray(self.valid, dtype=bool)
        if self.repaired is None:
            self.repaired = np.zeros((n, j), dtype=bool)
        self.repaired = np.asarray(self.repaired, dtype=bool)
        if self.valid.shape != (n, j) or self.repaired.shape != (n, j):
            raise ValueError("valid and repaired must have the shape of angles")
        if n > 1 and not np.all(np.diff(self.times) > 0):
            raise ValueError("times must be strictly increasing")

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if self.n_frames > 1 else 0.0

    def column(self, joint: str) -> np.ndarray:
        """Angles of one joint, shape (n_frames,) (a view)."""
        try:
            return self.angles[:, self.joints.index(joint)]
        except ValueError:
            raise KeyError(f"trajectory has no joint {joint!r}; it has {', '.join(self.joints)}") from None

    def select(self, joints: list[str] | tuple[str, ...]) -> "JointTrajectory":
        """A copy restricted to ``joints`` (in that order)."""
        idx = [self.joints.index(j) for j in joints]
        return JointTrajectory(
            times=self.times.copy(), angles=self.angles[:, idx].copy(), joints=tuple(joints),
            valid=self.valid[:, idx].copy(), repaired=self.repaired[:, idx].copy(),
            source=self.source, meta=dict(self.meta),
        )


#: Human joint angles the capture layer computes (degrees), in column order.
#: Conventions (body-centred torso frame; see README "Angle conventions"):
#: shoulder pitch 0 = arm hanging, +90 = arm straight forward, 180 = overhead;
#: shoulder roll 0 = arm in the sagittal plane, + = lifted sideways away from
#: the body; elbow 0 = straight, + = flexed; head yaw + = turned to the person's
#: left; torso lean + = leaning forward from the vertical.
HUMAN_ANGLES: tuple[str, ...] = (
    "left_shoulder_pitch",
    "left_shoulder_roll",
    "left_elbow",
    "right_shoulder_pitch",
    "right_shoulder_roll",
    "right_elbow",
    "head_yaw",
    "torso_lean",
)
