"""Clip -> BVH channels: the inverse of forward kinematics, for writing clips read from BVH.

A clip from :func:`core.io.bvh.read_bvh` keeps its hierarchy in
``meta["bvh_joints"]`` (plain JSON-safe data, so clips can go into the motion
library) and its global joint rotations in ``orientations``. The channel
values are recovered per joint: local rotation ``L = G_parent^T @ G_joint``
decomposed into the joint's Euler order, local translation
``G_parent^T @ (p_joint - p_parent) / scale`` for its position channels.
The angles may differ from the original file's (Euler angles are not unique)
but give the same poses.
"""

from __future__ import annotations

import numpy as np

from core.io.bvh_parse import BvhData, BvhJoint
from core.skeleton import SkeletonClip

_AXIS = {"X": 0, "Y": 1, "Z": 2}
#: Rotation taking a file's frame to +y up, per up axis of the file (:func:`core.io.bvh.read_bvh`).
UP_ROTATIONS: dict[str, np.ndarray] = {
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),  # (x, y, z) -> (x, z, -y)
}


def hierarchy_meta(data: BvhData) -> list[dict]:
    """JSON-safe description of the hierarchy (names, parents, offsets, channels)."""
    return [{"name": j.name, "parent": j.parent, "offset": [float(v) for v in j.offset],
             "channels": list(j.channels), "end_site": j.end_site} for j in data.joints]


def _joints_from_meta(items: list[dict]) -> list[BvhJoint]:
    return [BvhJoint(name=str(d["name"]), parent=int(d["parent"]), offset=np.asarray(d["offset"], dtype=float),
                     channels=tuple(d["channels"]), end_site=bool(d["end_site"])) for d in items]


def _axis_rot(axis: int, radians: np.ndarray) -> np.ndarray:
    c, s = np.cos(radians), np.sin(radians)
    out = np.zeros(radians.shape + (3, 3))
    j, k = (axis + 1) % 3, (axis + 2) % 3
    out[..., axis, axis] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_from_matrices(rot: np.ndarray, order: str) -> np.ndarray:
    """Euler angles for ``R = R_a @ R_b @ R_c`` (``order`` = "abc", three distinct axes).

    Parameters
    ----------
    rot : ndarray, shape (n, 3, 3)
    order : str
        e.g. ``"ZYX"`` for ``Zrotation Yrotation Xrotation``.

    Returns
    -------
    ndarray, shape (n, 3)
        Degrees, in ``order``; the middle angle is in [-90, 90].
    """
    i, j, k = (_AXIS[a] for a in order)
    parity = 1.0 if (j - i) % 3 == 1 else -1.0  # XYZ, YZX, ZXY are cyclic
    beta = np.arcsin(np.clip(parity * rot[:, i, k], -1.0, 1.0))
    alpha = np.arctan2(-parity * rot[:, j, k], rot[:, k, k])
    # The third angle from what is left, which stays right at gimbal lock (where alpha's atan2 is 0/0).
    rest = np.swapaxes(_axis_rot(j, beta), 1, 2) @ np.swapaxes(_axis_rot(i, alpha), 1, 2) @ rot
    m, n = (k + 1) % 3, (k + 2) % 3
    gamma = np.arctan2(rest[:, n, m], rest[:, m, m])
    return np.rad2deg(np.stack([alpha, beta, gamma], axis=1))


def _rotation_channels(local: np.ndarray, axes: list[str]) -> np.ndarray:
    """Angles (n, len(axes)) for the rotation channels ``axes`` (1 to 3 of X, Y, Z)."""
    if not axes:
        return np.zeros((local.shape[0], 0))
    # One or two channels: decompose with the missing axes last; their angles are zero for poses
    # this joint can hold.
    full = axes + [a for a in "XYZ" if a not in axes]
    return euler_from_matrices(local, "".join(full))[:, : len(axes)]


def clip_to_bvh_data(clip: SkeletonClip) -> BvhData:
    """Rebuild :class:`BvhData` from a clip read from BVH (see the module docstring).

    Raises
    ------
    ValueError
        The clip has no BVH hierarchy or no orientations.
    """
    items = clip.meta.get("bvh_joints")
    if not items or clip.orientations is None:
        raise ValueError("this clip has no BVH hierarchy (BVH export needs joint rotations, so only clips "
                         "read from BVH can be written back)")
    if not clip.valid.all():
        raise ValueError("BVH cannot store invalid (lost) joints; this clip has some")
    joints = _joints_from_meta(items)
    if [j.name for j in joints] != list(clip.joint_set.joints):
        raise ValueError("meta['bvh_joints'] does not match the clip's joints")
    scale = float(clip.meta.get("scale", 1.0))
    frame_time = float(clip.meta.get("frame_time") or (1.0 / clip.frame_rate if clip.n_frames > 1 else 1 / 30))
    pos, rot = clip.positions, clip.orientations
    turn = UP_ROTATIONS.get(str(clip.meta.get("up", "y")))
    if turn is not None and not np.array_equal(turn, np.eye(3)):  # read_bvh turned a Z-up file to +y up: write it back in the file's own frame
        pos = pos @ turn
        rot = np.einsum("ji,nkjl->nkil", turn, rot)
    columns = []
    for index, joint in enumerate(joints):
        if not joint.channels:
            continue
        if joint.parent < 0:
            local_rot, local_t = rot[:, index], pos[:, index] / scale
        else:
            parent_t = np.swapaxes(rot[:, joint.parent], 1, 2)
            local_rot = parent_t @ rot[:, index]
            local_t = np.einsum("nij,nj->ni", parent_t, pos[:, index] - pos[:, joint.parent]) / scale
        rot_axes = [c[0] for c in joint.channels if c.endswith("rotation")]
        angles = _rotation_channels(local_rot, rot_axes)
        values = np.empty((clip.n_frames, len(joint.channels)))
        r = 0
        for c, ch in enumerate(joint.channels):
            if ch.endswith("position"):
                values[:, c] = local_t[:, _AXIS[ch[0]]]
            else:
                values[:, c] = angles[:, r]
                r += 1
        columns.append(values)
    motion = np.concatenate(columns, axis=1) if columns else np.zeros((clip.n_frames, 0))
    return BvhData(joints=joints, frame_time=frame_time, motion=motion, source=clip.source)
