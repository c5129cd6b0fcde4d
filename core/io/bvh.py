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
* Coordinates are the file's, scaled to metres by ``scale``, with +y up
  (the BVH convention). Files written Z-up (Blender exports, some 3ds Max
  and motion-builder pipelines) are turned to +y up: ``up="auto"`` detects
  them from the pose (the spine, hips to neck, points along +z over the
  clip), ``up="z"`` forces the turn and ``up="y"`` forbids it. The turn is
  ``(x, y, z) -> (x, z, -y)``, a rotation, so handedness and sides are kept;
  ``clip.meta["up"]`` says which axis was up in the file.
* Checked during development against the forward kinematics of the
  ``pybvh`` 0.9.0 package on the test files (agreement to 1e-14).
* End sites become joints named ``<parent>_end`` (e.g. the top of the head).

Units
-----
BVH files carry no unit. ``read_bvh(path, scale=None)`` picks, among metres,
centimetres, millimetres, inches, feet and CMU units (the CMU ASF->BVH
conversions use 1 unit = 1/0.45 inch = 0.05644 m), the one that makes the
performer's hip height (hip centre above the lowest joint, median over the
clip's frames) closest to 0.95 m; a skeleton without legs is sized by its
height against 0.8 m (hips to head top). The frames are used, not the
zero-channel rest pose, because many rigs (the Bandai Namco files among
them) lay their rest pose out along the bones' local axes, not standing.
Give ``scale`` (metres per file unit) to override; the choice is in
``clip.meta["units"]`` and ``clip.meta["scale"]``.

Joint roles
-----------
:func:`core.joint_sets.bvh_joint_set` matches the names of every common rig
(:mod:`core.rig_names`); ``joint_map`` (role -> joint name, e.g. from
``--joint-map FILE.toml``) overrides it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from core.errors import InputFormatError
from core.io.atomic import atomic_write_text
from core.io.bvh_export import UP_ROTATIONS, clip_to_bvh_data, hierarchy_meta
from core.io.bvh_parse import CHANNEL_NAMES, BvhData, BvhJoint, bvh_text, parse_bvh_text, read_bvh_text
from core.joint_sets import bvh_joint_set
from core.skeleton import JointSet, SkeletonClip

__all__ = ["BvhData", "BvhJoint", "CHANNEL_NAMES", "read_bvh", "write_bvh", "read_bvh_data",
           "forward_kinematics", "rest_positions", "guess_scale", "detect_up", "UNIT_SCALES", "UP_AXES",
           "UP_ROTATIONS"]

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
#: Choices of ``read_bvh(up=...)``.
UP_AXES = ("auto", "y", "z")
#: ``up="auto"`` turns a file only when its spine is this close to +z (cosine) and closer to it than to +y.
_Z_UP_COS = 0.7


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


def _sample_frames(n: int, at_most: int = 240) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, at_most)).round().astype(int)) if n else np.zeros(0, int)


def guess_scale(data: BvhData, positions: np.ndarray | None = None,
                joint_set: JointSet | None = None) -> tuple[float, str]:
    """Metres per file unit from the performer's size (see the module docstring).

    Parameters
    ----------
    data : BvhData
    positions : ndarray, shape (n_frames, n_joints, 3), optional
        Joint positions in file units with +y up (forward kinematics at scale
        1, turned up); default: the rest pose.
    joint_set : JointSet, optional
        For the hip centre; default: the first root.

    Returns
    -------
    scale : float
    unit : str
        Key of :data:`UNIT_SCALES`.
    """
    if positions is None or positions.shape[0] == 0:
        positions = rest_positions(data)[None]
    frames = positions[_sample_frames(positions.shape[0])]
    hip = joint_set.canonical_index("hip_center") if joint_set is not None else None
    if hip is None:
        hip = next(j for j, joint in enumerate(data.joints) if joint.parent < 0)
    y = frames[:, :, 1]
    extent = float(np.median(y.max(axis=1) - y.min(axis=1)))
    hip_height = float(np.median(frames[:, hip, 1] - y.min(axis=1)))
    if not extent > 0:
        return 1.0, "m"
    # Legs reach well below the hips: size by hip height, else by the upper body.
    size, reference = (hip_height, _HIP_HEIGHT_M) if hip_height > 0.3 * extent else (extent, _UPPER_BODY_M)
    unit = min(UNIT_SCALES, key=lambda u: abs(math.log(UNIT_SCALES[u] * size / reference)))
    return UNIT_SCALES[unit], unit


def detect_up(positions: np.ndarray, joint_set: JointSet) -> str:
    """Which file axis is up, ``"y"`` or ``"z"``: where the spine points over the clip.

    Parameters
    ----------
    positions : ndarray, shape (n_frames, n_joints, 3)
        Any unit, the file's frame.
    joint_set : JointSet
        Needs ``hip_center`` (or ``spine``) and ``neck`` (or ``head``); without
        them the BVH convention (+y) is kept.

    Returns
    -------
    str
        ``"z"`` when the median spine direction is within about 45 degrees of
        +z and nearer +z than +y, else ``"y"``.
    """
    idx = joint_set.canonical_indices()
    bottom = idx.get("hip_center", idx.get("spine"))
    top = idx.get("neck", idx.get("head"))
    if bottom is None or top is None or bottom == top or positions.shape[0] == 0:
        return "y"
    frames = _sample_frames(positions.shape[0])
    spine = positions[frames, top] - positions[frames, bottom]
    with np.errstate(invalid="ignore", divide="ignore"):
        spine = spine / np.linalg.norm(spine, axis=1, keepdims=True)
    direction = np.nanmedian(spine, axis=0) if np.isfinite(spine).any() else np.array([0.0, 1.0, 0.0])
    norm = float(np.linalg.norm(direction))
    if not norm > 0:
        return "y"
    direction = direction / norm
    return "z" if direction[2] >= _Z_UP_COS and direction[2] > direction[1] else "y"


def read_bvh_data(path: str | Path) -> BvhData:
    """Parse a BVH file without kinematics (raw channels in file units).

    Raises
    ------
    InputFormatError
        Malformed file, naming the file and line.
    """
    path = Path(path)
    return parse_bvh_text(read_bvh_text(path), path)  # size-limited; UTF-8, else Latin-1 joint names


def read_bvh(path: str | Path, scale: float | None = None, joint_map: Mapping[str, str] | None = None,
             up: str = "auto") -> SkeletonClip:
    """Read a BVH file into joint positions (metres, +y up) and global rotations.

    Parameters
    ----------
    path : str or Path
    scale : float, optional
        Metres per file unit; ``None`` guesses it (see the module docstring).
    joint_map : mapping of str to str, optional
        Canonical role -> joint name, overriding the name matching
        (:func:`core.rig_names.load_joint_map`).
    up : {"auto", "y", "z"}
        The file's up axis; ``"auto"`` detects it (:func:`detect_up`).

    Returns
    -------
    SkeletonClip
        Joint set from :func:`core.joint_sets.bvh_joint_set` over every joint
        and end site in file order; ``orientations`` shape
        (n_frames, n_joints, 3, 3); every joint valid; ``times`` = frame index
        times ``Frame Time``. ``meta`` (JSON-safe) holds ``frame_time``,
        ``scale``, ``units``, ``up`` and ``bvh_joints`` (the hierarchy, for export).

    Raises
    ------
    InputFormatError
        Malformed file, naming the file and line; a joint map naming a joint
        the file does not have.
    """
    if up not in UP_AXES:
        raise ValueError(f"up must be one of {', '.join(UP_AXES)}, got {up!r}")
    data = read_bvh_data(path)
    names = [j.name for j in data.joints]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputFormatError(f"joint name {dup!r} appears twice in the hierarchy", path)
    joint_set = bvh_joint_set(names, [j.parent for j in data.joints], name="bvh", joint_map=joint_map,
                              source=str(path))
    positions, orientations = forward_kinematics(data, 1.0)
    if up == "auto":
        up = detect_up(positions, joint_set)
    if up != "y":
        turn = UP_ROTATIONS[up]
        positions = positions @ turn.T
        orientations = np.einsum("ij,nkjl->nkil", turn, orientations)
    if scale is None:
        scale, unit = guess_scale(data, positions, joint_set)
    else:
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a positive number of metres per unit, got {scale!r}")
        unit = "given"
    positions *= scale
    times = np.arange(data.n_frames) * data.frame_time
    return SkeletonClip(joint_set=joint_set, times=times, positions=positions,
                        valid=np.ones(positions.shape[:2], dtype=bool), source=str(path),
                        orientations=orientations,
                        meta={"format": "bvh", "frame_time": data.frame_time, "scale": float(scale), "units": unit,
                              "up": up, "bvh_joints": hierarchy_meta(data)})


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
