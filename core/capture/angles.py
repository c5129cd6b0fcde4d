"""Geometric joint angles in a body-centred torso frame (the paper's first layer).

Conventions (degrees everywhere; see also :data:`core.trajectory.HUMAN_ANGLES`):

* Torso frame from the canonical joints: ``L = unit(left_shoulder -
  right_shoulder)`` (the person's left), ``U = neck - hip_center`` (fallback
  ``neck - spine``, then ``head - neck``) made orthogonal to ``L`` and unit,
  ``F = cross(L, U)`` (the person's forward). The frame moves with the body, so
  where the sensor stands does not matter.
* Per arm, the upper arm ``a = elbow - shoulder`` has components
  ``(a_F, a_out, a_U)`` with ``a_out = a.L`` (left arm) or ``-a.L`` (right arm):
  shoulder roll ``r = asin(a_out / |a|)`` (+ lifted sideways, away from the
  body), shoulder pitch ``p = atan2(a_F, -a_U)`` (0 hanging, +90 forward, 180
  overhead), so that ``a = R_L(p) R_F(r) (-U)`` as on the robot's chain.
* Elbow flexion: the angle between the upper arm ``a`` and the forearm
  ``f = wrist - elbow`` (0 straight), the paper's Eq. 7-8.
* Torso lean: angle of ``U`` from the source's vertical (+y) in the sagittal
  plane (spanned by ``U`` and ``F``), + leaning forward.
* Head yaw: only where the source has joint orientations (BVH): rotation of the
  head about ``U`` relative to the torso, + turned to the person's left.
  Otherwise NaN.

Pitch is reported in ``[PITCH_LOW, PITCH_LOW + 360)`` for a single frame: a
human arm cannot point straight backwards-and-up, so the cut sits there and an
arm raised past overhead reads 190 rather than -170. Recorded clips are further
unwrapped over time (see :func:`unwrap_pitch`).
"""

from __future__ import annotations

import numpy as np

from core.capture.segments import segment_medians
from core.joint_roles import require_roles
from core.skeleton import JointSet, SkeletonClip
from core.trajectory import HUMAN_ANGLES

#: Where the single-frame pitch range starts (degrees): pitch is in [-90, 270).
PITCH_LOW = -90.0

#: Unwrapped clip pitch may run past the single-frame cut, but only this far:
#: a longer excursion is a tracker glitch, folded back by :func:`unwrap_pitch`.
PITCH_UNWRAP_LOW = -150.0
PITCH_UNWRAP_HIGH = 300.0

#: Physically reachable range of each human angle (degrees), for sanity checks.
PHYSICAL_RANGES: dict[str, tuple[float, float]] = {
    "left_shoulder_pitch": (PITCH_UNWRAP_LOW, PITCH_UNWRAP_HIGH),
    "left_shoulder_roll": (-90.0, 90.0),
    "left_elbow": (0.0, 180.0),
    "right_shoulder_pitch": (PITCH_UNWRAP_LOW, PITCH_UNWRAP_HIGH),
    "right_shoulder_roll": (-90.0, 90.0),
    "right_elbow": (0.0, 180.0),
    "head_yaw": (-120.0, 120.0),
    # Against the source's vertical, which need not be the room's (the MSR
    # Kinect was tilted: upright subjects read about +25), so a deep bend can
    # pass 90; the bound is geometric (upside down).
    "torso_lean": (-180.0, 180.0),
}

#: Column index of each human angle.
COL = {name: i for i, name in enumerate(HUMAN_ANGLES)}

#: Canonical joints each angle depends on (for validity and glitch bookkeeping).
ANGLE_JOINTS: dict[str, tuple[str, ...]] = {
    "left_shoulder_pitch": ("left_shoulder", "left_elbow"),
    "left_shoulder_roll": ("left_shoulder", "left_elbow"),
    "left_elbow": ("left_shoulder", "left_elbow", "left_wrist"),
    "right_shoulder_pitch": ("right_shoulder", "right_elbow"),
    "right_shoulder_roll": ("right_shoulder", "right_elbow"),
    "right_elbow": ("right_shoulder", "right_elbow", "right_wrist"),
    "head_yaw": ("head",),
    "torso_lean": (),
}


def torso_roles(joint_set: JointSet) -> tuple[int, int, int, int]:
    """Indices used for the torso frame: (left_shoulder, right_shoulder, up_top, up_bottom).

    ``U = positions[up_top] - positions[up_bottom]``.

    Raises
    ------
    JointRoleError
        (a ``ValueError``) The joint set lacks a required role; the message
        lists the joints found and the nearest candidates per missing role.
    ValueError
        The joint set maps neither hips/spine nor head.
    """
    idx = joint_set.canonical_indices()
    require_roles(joint_set)
    for bottom in ("hip_center", "spine"):
        if bottom in idx:
            return idx["left_shoulder"], idx["right_shoulder"], idx["neck"], idx[bottom]
    if "head" in idx:
        return idx["left_shoulder"], idx["right_shoulder"], idx["head"], idx["neck"]
    raise ValueError(f"joint set {joint_set.name!r} maps none of hip_center, spine, head: no torso up axis")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def torso_frames(positions: np.ndarray, joint_set: JointSet) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body axes per frame.

    Parameters
    ----------
    positions : ndarray, shape (n_frames, n_joints, 3)
    joint_set : JointSet

    Returns
    -------
    L, U, F : ndarray, shape (n_frames, 3) each
        Unit vectors (person's left, up, forward); NaN where the frame cannot
        give them.
    """
    ls, rs, top, bottom = torso_roles(joint_set)
    with np.errstate(invalid="ignore", divide="ignore"):
        L = _unit(positions[:, ls] - positions[:, rs])
        up = positions[:, top] - positions[:, bottom]
        U = _unit(up - np.sum(up * L, axis=-1, keepdims=True) * L)
        F = np.cross(L, U)
    return L, U, F


def _arm_angles(a: np.ndarray, f: np.ndarray, L: np.ndarray, U: np.ndarray, F: np.ndarray,
                side: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pitch, roll, elbow (degrees, shape (n,)) of one arm; ``side`` is +1 left, -1 right."""
    a_f = np.sum(a * F, axis=-1)
    a_u = np.sum(a * U, axis=-1)
    a_out = side * np.sum(a * L, axis=-1)
    a_len = np.linalg.norm(a, axis=-1)
    roll = np.degrees(np.arcsin(np.clip(a_out / a_len, -1.0, 1.0)))
    pitch = np.degrees(np.arctan2(a_f, -a_u))
    pitch = np.where(pitch < PITCH_LOW, pitch + 360.0, pitch)
    # Roll alone would survive a lost up axis; the two shoulder angles go together.
    roll = np.where(np.isnan(pitch), np.nan, roll)
    # atan2 of |a x f| and a.f is accurate at 0 and 180 degrees, unlike acos.
    cross = np.linalg.norm(np.cross(a, f), axis=-1)
    elbow = np.degrees(np.arctan2(cross, np.sum(a * f, axis=-1)))
    return pitch, roll, elbow


def positions_to_angles(positions: np.ndarray, joint_set: JointSet,
                        orientations: np.ndarray | None = None) -> np.ndarray:
    """Human angles of every frame, vectorised (no per-frame Python loop).

    Parameters
    ----------
    positions : ndarray, shape (n_frames, n_joints, 3)
        Metres, +y up; NaN for invalid joints.
    joint_set : JointSet
    orientations : ndarray, shape (n_frames, n_joints, 3, 3), optional
        Global joint rotation matrices; needed for ``head_yaw``.

    Returns
    -------
    ndarray, shape (n_frames, len(HUMAN_ANGLES))
        Degrees in :data:`HUMAN_ANGLES` order; NaN where an angle cannot be
        computed (lost joints, degenerate geometry, no orientation data).
    """
    positions = np.asarray(positions, dtype=np.float64)
    idx = joint_set.canonical_indices()
    L, U, F = torso_frames(positions, joint_set)
    out = np.full((positions.shape[0], len(HUMAN_ANGLES)), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        for side_name, side in (("left", 1.0), ("right", -1.0)):
            sh = positions[:, idx[f"{side_name}_shoulder"]]
            el = positions[:, idx[f"{side_name}_elbow"]]
            wr = positions[:, idx[f"{side_name}_wrist"]]
            pitch, roll, elbow = _arm_angles(el - sh, wr - el, L, U, F, side)
            out[:, COL[f"{side_name}_shoulder_pitch"]] = pitch
            out[:, COL[f"{side_name}_shoulder_roll"]] = roll
            out[:, COL[f"{side_name}_elbow"]] = elbow
        # World vertical seen from the body: leaning forward by t gives y = cos t U - sin t F.
        out[:, COL["torso_lean"]] = np.degrees(np.arctan2(-F[:, 1], U[:, 1]))
        if orientations is not None and "head" in idx:
            out[:, COL["head_yaw"]] = head_yaw(orientations, joint_set, L, U, F)
    return out


def head_reference_joint(joint_set: JointSet) -> int:
    """Joint whose orientation carries the shoulders (their nearest common ancestor).

    Head yaw is measured relative to this joint's rotation. Without a
    hierarchy, the neck is used.
    """
    idx = joint_set.canonical_indices()
    parents = joint_set.parents
    if not parents:
        return idx["neck"]

    def chain(j: int) -> list[int]:
        out = []
        while j >= 0 and j not in out:
            out.append(j)
            j = parents[j]
        return out

    left = chain(parents[idx["left_shoulder"]])
    right = set(chain(parents[idx["right_shoulder"]]))
    for j in left:
        if j in right:
            return j
    return idx["neck"]


def head_yaw(orientations: np.ndarray, joint_set: JointSet, L: np.ndarray, U: np.ndarray,
             F: np.ndarray) -> np.ndarray:
    """Head rotation about the torso's up axis (degrees, + toward the person's left).

    The head's forward is the torso's forward carried by the head's rotation
    relative to the shoulder-carrying joint: ``h = R_head R_ref^T F``, so a head
    rigidly following the torso reads 0 whatever the rest pose's axes are.

    Parameters
    ----------
    orientations : ndarray, shape (n_frames, n_joints, 3, 3)
    joint_set : JointSet
    L, U, F : ndarray, shape (n_frames, 3)

    Returns
    -------
    ndarray, shape (n_frames,)
    """
    head = joint_set.canonical_index("head")
    ref = head_reference_joint(joint_set)
    r_rel = np.einsum("nij,nkj->nik", orientations[:, head], orientations[:, ref])
    h = np.einsum("nij,nj->ni", r_rel, F)
    return np.degrees(np.arctan2(np.sum(h * L, axis=-1), np.sum(h * F, axis=-1)))


def unwrap_pitch(pitch: np.ndarray) -> np.ndarray:
    """Make pitch series continuous across the 360-degree cut.

    NaNs are skipped; each series is shifted by a whole number of turns so its
    median lies in ``[PITCH_LOW, PITCH_LOW + 360)``, and samples that the
    unwrapping carried outside ``[PITCH_UNWRAP_LOW, PITCH_UNWRAP_HIGH)``
    (a glitch near the shoulder's singular pose, arm straight out sideways,
    read as a whole turn) are folded back by one turn.

    Parameters
    ----------
    pitch : ndarray, shape (n_frames,) or (n_frames, k)
        One series per column.

    Returns
    -------
    ndarray, same shape
    """
    pitch = np.asarray(pitch, dtype=np.float64)
    if pitch.ndim == 1:
        return unwrap_pitch_stacked(pitch[:, None], np.array([0, pitch.shape[0]]))[:, 0]
    return unwrap_pitch_stacked(pitch, np.array([0, pitch.shape[0]]))


def unwrap_pitch_stacked(pitch: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """:func:`unwrap_pitch` on every column of every stacked clip at once.

    Parameters
    ----------
    pitch : ndarray, shape (n_frames, k)
    bounds : ndarray of int, shape (n_clips + 1,)
        Frame offsets of the clips; each clip is unwrapped on its own.

    Returns
    -------
    ndarray, shape (n_frames, k)
    """
    n = pitch.shape[0]
    if n == 0:
        return pitch.copy()
    bounds = np.asarray(bounds)
    finite = np.isfinite(pitch)
    if finite.all() and pitch.min() >= PITCH_LOW and pitch.max() < PITCH_LOW + 360.0:
        steps = np.abs(np.diff(pitch, axis=0))
        steps[bounds[1:-1] - 1] = 0.0
        if n < 2 or steps.max() < 180.0:
            return pitch.copy()  # nothing to unwrap, shift or fold (the usual case)
    # Skip NaNs: each sample is compared with the last finite one before it.
    row = np.arange(n)[:, None]
    last = np.maximum.accumulate(np.where(finite, row, -1), axis=0)
    filled = np.take_along_axis(pitch, np.maximum(last, 0), axis=0)
    step = np.zeros(pitch.shape)
    step[1:] = np.diff(filled, axis=0)
    step[bounds[1:-1]] = 0.0  # no step from one clip into the next
    step[~np.isfinite(step)] = 0.0
    # np.unwrap's rule: a step beyond half a turn is the short way round.
    wrapped = np.mod(step + 180.0, 360.0) - 180.0
    wrapped = np.where((wrapped == -180.0) & (step > 0), 180.0, wrapped)
    correction = np.where(np.abs(step) >= 180.0, wrapped - step, 0.0)
    total = np.cumsum(correction, axis=0)
    lengths = np.diff(bounds)
    start_total = np.repeat(total[bounds[:-1]] - correction[bounds[:-1]], lengths, axis=0)
    vals = pitch + (total - start_total)
    med = np.repeat(segment_medians(vals, bounds), lengths, axis=0)
    with np.errstate(invalid="ignore"):
        vals = vals - 360.0 * np.floor((np.where(np.isfinite(med), med, PITCH_LOW) - PITCH_LOW) / 360.0)
        vals = np.where(vals >= PITCH_UNWRAP_HIGH,
                        vals - 360.0 * np.ceil((vals - PITCH_UNWRAP_HIGH + 1e-9) / 360.0), vals)
        vals = np.where(vals < PITCH_UNWRAP_LOW, vals + 360.0 * np.ceil((PITCH_UNWRAP_LOW - vals) / 360.0), vals)
    return vals


def clip_angles(clip: SkeletonClip) -> np.ndarray:
    """Raw (unrepaired, unsmoothed) angles of a clip, shape (n_frames, len(HUMAN_ANGLES))."""
    return positions_to_angles(clip.positions, clip.joint_set, clip.orientations)
