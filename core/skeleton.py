"""Skeleton data model: frames of 3D joint positions with a validity mask.

Every source (MSR text, BVH, CSV, OSC, camera, the demo performer) produces a
:class:`SkeletonClip` (recorded) or :class:`SkeletonFrame` objects (live). The
angle layer only needs the *canonical joints* listed in :data:`CANONICAL_JOINTS`;
each :class:`JointSet` says which of its joints plays each canonical role.

Coordinates are metres in the source's frame with +y up (Kinect camera frame,
BVH/CMU convention). The angle layer builds a body-centred frame, so the
sensor's position does not matter.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

#: Joints the angle layer uses. ``head`` and ``neck`` and the shoulder/elbow/
#: wrist chain are required; the hips are used for the torso frame when present.
CANONICAL_JOINTS: tuple[str, ...] = (
    "head",
    "neck",
    "spine",
    "hip_center",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_hip",
    "right_hip",
)

#: Canonical joints that must be mapped for arm angles to be computed.
REQUIRED_CANONICAL: tuple[str, ...] = (
    "neck",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
)

#: Bones used for the drawing of a skeleton, as canonical-joint pairs.
CANONICAL_BONES: tuple[tuple[str, str], ...] = (
    ("head", "neck"),
    ("neck", "spine"),
    ("spine", "hip_center"),
    ("neck", "left_shoulder"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("neck", "right_shoulder"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("hip_center", "left_hip"),
    ("hip_center", "right_hip"),
)


@dataclass(frozen=True)
class JointSet:
    """A named list of joints and their mapping onto canonical roles.

    Parameters
    ----------
    name : str
        Identifier, e.g. ``"kinect_v1"``.
    joints : tuple of str
        Joint names in storage order (the column order of positions).
    canonical : Mapping[str, str]
        Canonical role -> joint name in ``joints``.
    parents : tuple of int, optional
        Parent index of each joint (-1 for roots), for drawing; empty if unknown.
    """

    name: str
    joints: tuple[str, ...]
    canonical: Mapping[str, str]
    parents: tuple[int, ...] = ()

    @property
    def rig_key(self) -> tuple:
        """What makes two joint sets the same rig (hashable): equal keys, interchangeable clips.

        Every BVH file read builds its own JointSet; clips of files with the same rig
        are batched together by this key instead of by identity.
        """
        return (self.name, self.joints, tuple(sorted(self.canonical.items())), self.parents)

    def __post_init__(self) -> None:
        if len(set(self.joints)) != len(self.joints):
            raise ValueError(f"joint set {self.name!r}: duplicate joint names")
        for role, joint in self.canonical.items():
            if role not in CANONICAL_JOINTS:
                raise ValueError(f"joint set {self.name!r}: unknown canonical role {role!r}")
            if joint not in self.joints:
                raise ValueError(f"joint set {self.name!r}: canonical {role!r} maps to unknown joint {joint!r}")
        if self.parents and len(self.parents) != len(self.joints):
            raise ValueError(f"joint set {self.name!r}: parents has {len(self.parents)} entries for {len(self.joints)} joints")

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def index(self, joint: str) -> int:
        """Storage index of a joint name (``KeyError`` naming the joint if absent)."""
        try:
            return self.joints.index(joint)
        except ValueError:
            raise KeyError(f"joint set {self.name!r} has no joint {joint!r}") from None

    def canonical_index(self, role: str) -> int | None:
        """Storage index of the joint playing a canonical role, or ``None``."""
        joint = self.canonical.get(role)
        return None if joint is None else self.joints.index(joint)

    def canonical_indices(self) -> dict[str, int]:
        """Canonical role -> storage index for every mapped role."""
        return {role: self.joints.index(j) for role, j in self.canonical.items()}

    def missing_required(self) -> list[str]:
        """Required canonical roles that this joint set does not map."""
        return [r for r in REQUIRED_CANONICAL if r not in self.canonical]


@dataclass
class SkeletonClip:
    """A recorded sequence of skeleton frames.

    Attributes
    ----------
    joint_set : JointSet
        What each joint column is.
    times : ndarray, shape (n_frames,)
        Seconds, strictly increasing.
    positions : ndarray, shape (n_frames, n_joints, 3)
        Metres, float64. Entries of invalid joints are NaN.
    valid : ndarray of bool, shape (n_frames, n_joints)
        False where the tracker lost the joint (a lost frame is all False).
    source : str
        Where the clip came from (file path or URL), for messages.
    orientations : ndarray, shape (n_frames, n_joints, 3, 3), optional
        Global rotation matrices per joint where the source has them (BVH).
    """

    joint_set: JointSet
    times: np.ndarray
    positions: np.ndarray
    valid: np.ndarray
    source: str = ""
    orientations: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.valid = np.asarray(self.valid, dtype=bool)
        n = self.times.shape[0]
        j = self.joint_set.n_joints
        if self.times.ndim != 1:
            raise ValueError("times must be 1-D")
        if self.positions.shape != (n, j, 3):
            raise ValueError(f"positions must have shape ({n}, {j}, 3), got {self.positions.shape}")
        if self.valid.shape != (n, j):
            raise ValueError(f"valid must have shape ({n}, {j}), got {self.valid.shape}")
        if n > 1 and not np.all(np.diff(self.times) > 0):
            raise ValueError("times must be strictly increasing")
        if self.orientations is not None:
            self.orientations = np.asarray(self.orientations, dtype=np.float64)
            if self.orientations.shape != (n, j, 3, 3):
                raise ValueError(f"orientations must have shape ({n}, {j}, 3, 3)")
        # Invalid joints carry NaN so that nothing downstream can use them by accident.
        self.positions[~self.valid] = np.nan

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if self.n_frames > 1 else 0.0

    @property
    def frame_rate(self) -> float:
        """Median frames per second (0 for a single frame)."""
        if self.n_frames < 2:
            return 0.0
        return float(1.0 / np.median(np.diff(self.times)))

    @property
    def lost_frames(self) -> np.ndarray:
        """Bool mask, shape (n_frames,): frames where no joint is valid."""
        return ~self.valid.any(axis=1)

    def frame(self, i: int) -> "SkeletonFrame":
        """Frame ``i`` as a :class:`SkeletonFrame` (copies)."""
        return SkeletonFrame(
            joint_set=self.joint_set,
            time=float(self.times[i]),
            positions=self.positions[i].copy(),
            valid=self.valid[i].copy(),
        )


@dataclass
class SkeletonFrame:
    """One skeleton sample from a live source.

    Attributes
    ----------
    joint_set : JointSet
    time : float
        Seconds (source clock, or arrival time on ``time.monotonic()``).
    positions : ndarray, shape (n_joints, 3)
        Metres; NaN where invalid.
    valid : ndarray of bool, shape (n_joints,)
    """

    joint_set: JointSet
    time: float
    positions: np.ndarray
    valid: np.ndarray

    @property
    def lost(self) -> bool:
        return not bool(np.any(self.valid))


def clip_from_frames(frames: list[SkeletonFrame], source: str = "") -> SkeletonClip:
    """Stack live frames (same joint set, increasing times) into a clip."""
    if not frames:
        raise ValueError("no frames to stack")
    js = frames[0].joint_set
    return SkeletonClip(
        joint_set=js,
        times=np.array([f.time for f in frames]),
        positions=np.stack([f.positions for f in frames]),
        valid=np.stack([f.valid for f in frames]),
        source=source,
    )
