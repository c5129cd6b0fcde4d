"""BVH motion capture files: read (with forward kinematics to metres) and write.

Why hand-written: of the BVH packages on PyPI, ``bvh`` (0.3, 2017) is
unmaintained and has no kinematics; ``bvhio`` builds a per-joint object
hierarchy on PyGLM and says itself it aims at integrity, not performance;
``pybvh`` is vectorised but young, with a fast-changing API (0.1 to 0.9
within two years) and optional pandas/matplotlib layers. None reports *where*
a file is malformed, which this project requires (file and line in every
error, nothing half-parsed escaping), so a validating parser was needed
anyway; the format is small (:mod:`core.io.bvh_parse`), and forward
kinematics over all frames is a few vectorised numpy lines per joint.

Conventions
-----------
* Rotation channels compose as matrices left to right in the order listed
  (intrinsic axes): for ``Zrotation Yrotation Xrotation`` the local rotation is
  ``R = Rz(z) @ Ry(y) @ Rx(x)``, and ``p_parent = t + R @ p_local`` (degrees,
  right-handed, the standard BVH reading).
* Position channels give the joint's local translation on their axis,
  replacing that component of the OFFSET (roots in real files have
  ``OFFSET 0 0 0`` and absolute positions; joints with 6 channels repeat
  their offset there). Axes without a position channel use the OFFSET.
* Coordinates stay in the file's frame (+y up by BVH convention), scaled to
  metres by ``scale``; files written Z-up are not turned (the unit guess
  assumes +y up).
* Checked during development against the forward kinematics of the
  ``pybvh`` 0.9.0 package on the test files (agreement to 1e-14).
* End sites become joints named ``<parent>_end`` (e.g. the top of the head).

Units
-----
BVH files carry no unit. ``read_bvh(path, scale=None)`` picks, among metres,
centimetres, millimetres, inches, feet and CMU units (the CMU ASF->BVH
conversions use 1 unit = 1/0.45 inch = 0.05644 m), the one that makes the
rest pose's hip height (root height above the lowest joint) closest to
0.95 m; a skeleton without legs is sized by its rest height against 0.8 m
(hips to head top). Give ``scale`` (metres per file unit) to override; the
choice is in ``clip.meta["units"]`` and ``clip.meta["scale"]``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from core.errors import InputFormatError
from core.io.atomic import atomic_write_text
from core.io.bvh_export import clip_to_bvh_data, hierarchy_meta
from core.io.bvh_parse import CHANNEL_NAMES, BvhData, BvhJoint, bvh_text, parse_bvh_text, read_bvh_text
from core.joint_sets import bvh_joint_set
from core.skeleton import SkeletonClip

__all__ = ["BvhData", "BvhJoint", "CHANNEL_NAMES", "read_bvh", "write_bvh", "read_bvh_data",
           "forward_kinematics", "rest_positions", "guess_scale", "UNIT_SCALES"]

#: Metres per file unit of the units :func:`guess_scale` chooses from.
UNIT_SCALES: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "cmu (1/0.45 inch)": 0.0254 / 0.45,
    "foot": 0.3048,
}
_HIP_HEIGHT_M = 0.95
_UPPER_BODY_M = 0.8
_AXIS = {"X": 0, "Y": 1, "Z": 2}


_Quat = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # (w, x, y, z), each shape (n_frames,)


def _axis_quat(axis: str, degrees: np.ndarray) -> _Quat:
    half = np.deg2rad(degrees) * 0.5
    s = np.sin(half)
    zero = np.zeros_like(half)
    parts = [zero, zero, zero]
    parts[_AXIS[axis]] = s
    return (np.cos(half), *parts)


def _quat_mul(a: _Quat, b: _Quat) -> _Quat:
    """Hamilton product a * b (rotation b first, then a), elementwise over frames."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _quat_matrix(q: _Quat, out: np.ndarray) -> None:
    """Rotation matrices of unit quaternions into ``out``, shape (3, 3, n_frames)."""
    w, x, y, z = q
    out[0, 0] = 1 - 2 * (y * y + z * z)
    out[0, 1] = 2 * (x * y - w * z)
    out[0, 2] = 2 * (x * z + w * y)
    out[1, 0] = 2 * (x * y + w * z)
    out[1, 1] = 1 - 2 * (x * x + z * z)
    out[1, 2] = 2 * (y * z - w * x)
    out[2, 0] = 2 * (x * z - w * y)
    out[2, 1] = 2 * (y * z + w * x)
    out[2, 2] = 1 - 2 * (x * x + y * y)


def _local_transform(data: BvhData, j: int) -> tuple[np.ndarray, _Quat | None]:
    """Local translation, shape (3, n_frames), file units, and rotation of joint ``j`` (None: identity)."""
    joint = data.joints[j]
    t = np.repeat(joint.offset[:, None], data.n_frames, axis=1)
    rot: _Quat | None = None
    start = data.channel_start[j]
    for k, ch in enumerate(joint.channels):
        values = data.motion[:, start + k]
        if ch.endswith("position"):
            t[_AXIS[ch[0]]] = values
        else:
            r = _axis_quat(ch[0], values)
            rot = r if rot is None else _quat_mul(rot, r)
    return t, rot


def forward_kinematics(data: BvhData, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and rotations for every frame.

    Rotations are composed as quaternions, elementwise over all frames (a few
    array operations per joint, no per-frame loop), then turned into matrices.

    Parameters
    ----------
    data : BvhData
    scale : float
        Metres per file unit.

    Returns
    -------
    positions : ndarray, shape (n_frames, n_joints, 3)
        Metres (file units times ``scale``).
    orientations : ndarray, shape (n_frames, n_joints, 3, 3)
        Global rotation of each joint's frame; an end site has its parent's.
    """
    n, nj = data.n_frames, len(data.joints)
    identity: _Quat = (np.ones(n), np.zeros(n), np.zeros(n), np.zeros(n))
    quats: list[_Quat] = []
    mats = np.empty((nj, 3, 3, n))
    pos = np.empty((nj, 3, n))
    for j, joint in enumerate(data.joints):
        t, rot = _local_transform(data, j)
        p = joint.parent
        if p < 0:
            q = rot if rot is not None else identity
            pos[j] = t * scale
        else:
            q = _quat_mul(quats[p], rot) if rot is not None else quats[p]
            pos[j] = pos[p] + np.einsum("ikn,kn->in", mats[p], t) * scale
        quats.append(q)
        _quat_matrix(q, mats[j])
    return np.ascontiguousarray(pos.transpose(2, 0, 1)), np.ascontiguousarray(mats.transpose(3, 0, 1, 2))


def rest_positions(data: BvhData) -> np.ndarray:
    """Joint positions, shape (n_joints, 3), file units, with every channel at zero except root OFFSETs."""
    pos = np.zeros((len(data.joints), 3))
    for j, joint in enumerate(data.joints):
        pos[j] = joint.offset if joint.parent < 0 else pos[joint.parent] + joint.offset
    return pos


def guess_scale(data: BvhData) -> tuple[float, str]:
    """Metres per file unit from the rest pose's size (see the module docstring).

    Returns
    -------
    scale : float
    unit : str
        Key of :data:`UNIT_SCALES`.
    """
    rest = rest_positions(data)
    roots = [j for j, joint in enumerate(data.joints) if joint.parent < 0]
    y = rest[:, 1]
    extent = float(y.max() - y.min())
    hip_height = float(rest[roots[0], 1] - y.min())
    if extent <= 0:
        return 1.0, "m"
    # Legs reach well below the root: size by hip height, else by the upper body.
    size, reference = (hip_height, _HIP_HEIGHT_M) if hip_height > 0.3 * extent else (extent, _UPPER_BODY_M)
    unit = min(UNIT_SCALES, key=lambda u: abs(math.log(UNIT_SCALES[u] * size / reference)))
    return UNIT_SCALES[unit], unit


def read_bvh_data(path: str | Path) -> BvhData:
    """Parse a BVH file without kinematics (raw channels in file units).

    Raises
    ------
    InputFormatError
        Malformed file, naming the file and line.
    """
    path = Path(path)
    return parse_bvh_text(read_bvh_text(path), path)  # size-limited; UTF-8, else Latin-1 joint names


def read_bvh(path: str | Path, scale: float | None = None) -> SkeletonClip:
    """Read a BVH file into joint positions (metres) and global rotations.

    Parameters
    ----------
    path : str or Path
    scale : float, optional
        Metres per file unit; ``None`` guesses it (see the module docstring).

    Returns
    -------
    SkeletonClip
        Joint set from :func:`core.joint_sets.bvh_joint_set` over every joint
        and end site in file order; ``orientations`` shape
        (n_frames, n_joints, 3, 3); every joint valid; ``times`` = frame index
        times ``Frame Time``. ``meta`` (JSON-safe) holds ``frame_time``,
        ``scale``, ``units`` and ``bvh_joints`` (the hierarchy, for export).

    Raises
    ------
    InputFormatError
        Malformed file, naming the file and line.
    """
    data = read_bvh_data(path)
    if scale is None:
        scale, unit = guess_scale(data)
    else:
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a positive number of metres per unit, got {scale!r}")
        unit = "given"
    positions, orientations = forward_kinematics(data, scale)
    names = [j.name for j in data.joints]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputFormatError(f"joint name {dup!r} appears twice in the hierarchy", path)
    joint_set = bvh_joint_set(names, [j.parent for j in data.joints], name="bvh")
    times = np.arange(data.n_frames) * data.frame_time
    return SkeletonClip(joint_set=joint_set, times=times, positions=positions,
                        valid=np.ones(positions.shape[:2], dtype=bool), source=str(path),
                        orientations=orientations,
                        meta={"format": "bvh", "frame_time": data.frame_time, "scale": float(scale), "units": unit,
                              "bvh_joints": hierarchy_meta(data)})


def write_bvh(data: BvhData | SkeletonClip, path: str | Path, precision: int = 6) -> None:
    """Write BVH text atomically.

    Parameters
    ----------
    data : BvhData or SkeletonClip
        A clip must come from :func:`read_bvh` (it carries the hierarchy in
        ``meta["bvh_joints"]`` and the rotations in ``orientations``): BVH
        stores joint rotations, which positions alone do not determine. Its
        channels are recovered by :func:`core.io.bvh_export.clip_to_bvh_data`.
    path : str or Path
    precision : int
        Decimals written for offsets and channel values.
    """
    if isinstance(data, SkeletonClip):
        data = clip_to_bvh_data(data)
    for joint in data.joints:
        if joint.name != joint.name.strip() or not joint.name or "{" in joint.name or "}" in joint.name:
            raise ValueError(f"joint name {joint.name!r} cannot be written to BVH")
    atomic_write_text(path, bvh_text(data, precision=precision))
