"""Fixed-length descriptors of a segmented gesture: body-frame positions and limb directions.

A gesture take (a :class:`SkeletonClip` or a window of live frames) becomes one
feature vector, whatever its length, frame rate, joint set, where the player
stood and how tall they are:

* **Body frame per take.** Origin: the mean hip centre (else spine, else neck)
  over the take; axes: ``L`` = mean person's left (right -> left shoulder),
  ``U`` = mean torso up (hip centre -> neck) orthogonalised against ``L``,
  ``F = L x U``; scale: the median torso length. One frame for the whole take
  (not one per sample), so a bend or a lean still shows as motion; the sensor's
  tilt (about 25 degrees on MSR Action3D) and position do not.
* **Points.** The canonical joints of :mod:`core.skeleton` (what every source
  gives) plus knees and ankles where the joint set has them (found by name),
  so kicks and steps are visible from full-body trackers.
* **Limb directions.** Unit vectors of the bones (and of a few long chords:
  shoulder -> wrist, hip -> ankle, neck -> wrist, wrist -> wrist) in the body
  frame. They carry the joint angles (a limb direction in the torso frame *is*
  the shoulder pitch/roll of :mod:`core.capture.angles`, without its smoothing
  pass) and are independent of body size. The capture pipeline's own angles
  are not used: ``clip_to_angles`` costs about 35 ms per clip (repair and
  zero-phase filtering), seven times the 5 ms budget of one classification.
* **Descriptor.** The take resampled to :data:`N_SAMPLES` steps; the magnitudes
  of the first :data:`N_FOURIER` Fourier coefficients per segment of a
  temporal pyramid (1, 2, 4 segments; Wang et al. 2012, "Fourier temporal
  pyramid"), the segment means of the signals and of their absolute
  velocities (1, 2, 4, 8 segments: the order of events), and each channel's
  spread (std, min, max).

Mirroring (for gestures declared symmetric) swaps left and right points and
negates the ``L`` coordinate.

Why these choices: measured on MSR Action3D (docs/game.md), limb directions
plus points beat points alone, angles alone and DTW nearest-neighbour on the
same points.
"""

from __future__ import annotations

import functools
import re

import numpy as np

from core.errors import UPGError
from core.skeleton import CANONICAL_JOINTS, JointSet, SkeletonClip

#: Samples a take is resampled to before the pyramid is taken.
N_SAMPLES = 32
#: Fourier temporal pyramid: segments per level and low-frequency coefficients kept.
FOURIER_PYRAMID = (1, 2, 4)
N_FOURIER = 4
#: Temporal pyramid of segment means (the order of events within the take).
MEAN_PYRAMID = (1, 2, 4, 8)
#: Limb directions: (from, to) point roles; pairs whose roles a joint set lacks are skipped.
LIMBS: tuple[tuple[str, str], ...] = (
    ("neck", "head"), ("hip_center", "spine"), ("spine", "neck"),
    ("neck", "left_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("neck", "right_shoulder"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("hip_center", "left_hip"), ("hip_center", "right_hip"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("left_shoulder", "left_wrist"), ("right_shoulder", "right_wrist"), ("left_hip", "left_ankle"),
    ("right_hip", "right_ankle"), ("neck", "left_wrist"), ("neck", "right_wrist"),
    ("left_wrist", "right_wrist"),
)
#: Extra points found by joint name where the joint set has them.
EXTRA_POINTS = ("left_knee", "right_knee", "left_ankle", "right_ankle")
_EXTRA_RX = {
    f"{side}_{part}": re.compile(
        rf"^(?:{side}[_\s.-]?{part}|{side[0]}[_\s.-]{part}|{part}[_\s.-]?{side})$", re.IGNORECASE)
    for side in ("left", "right") for part in ("knee", "ankle")
}


class FeatureError(UPGError, ValueError):
    """A take cannot be described (no torso, too few valid frames)."""


def _find_extra(joint_set: JointSet, role: str) -> int | None:
    rx = _EXTRA_RX[role]
    for i, name in enumerate(joint_set.joints):
        if rx.match(name.split(":")[-1]):
            return i
    return None


def point_roles(joint_set: JointSet) -> tuple[str, ...]:
    """The points a joint set offers for features: canonical roles it maps, then knees/ankles found by name."""
    roles = [r for r in CANONICAL_JOINTS if r in joint_set.canonical]
    roles += [r for r in EXTRA_POINTS if _find_extra(joint_set, r) is not None]
    return tuple(roles)


def point_indices(joint_set: JointSet, roles: tuple[str, ...]) -> np.ndarray:
    """Storage index per role (-1 where the joint set lacks it), shape (len(roles),)."""
    return np.array(_point_indices(joint_set.name, joint_set.joints, tuple(sorted(joint_set.canonical.items())),
                                   roles), dtype=int)


@functools.lru_cache(maxsize=64)
def _point_indices(name: str, joints: tuple[str, ...], canonical: tuple[tuple[str, str], ...],
                   roles: tuple[str, ...]) -> tuple[int, ...]:
    # Cached: a live spotter asks for the same joint set many times a second, and the name matching is slow.
    joint_set = JointSet(name, joints, dict(canonical))
    canon = joint_set.canonical_indices()
    out = []
    for r in roles:
        if r in canon:
            out.append(canon[r])
        elif r in EXTRA_POINTS:
            i = _find_extra(joint_set, r)
            out.append(-1 if i is None else i)
        else:
            out.append(-1)
    return tuple(out)


def mirror_name(name: str) -> str:
    """``left_x`` <-> ``right_x`` (also ``l_``/``r_`` prefixes); other names unchanged."""
    for a, b in (("left_", "right_"), ("right_", "left_"), ("l_", "r_"), ("r_", "l_")):
        if name.startswith(a):
            return b + name[len(a):]
    return name


def _fill_gaps(x: np.ndarray) -> np.ndarray:
    """Linear interpolation over time of NaN rows per column, shape (n, k); edges held."""
    finite = np.isfinite(x)
    if finite.all():
        return x.copy()
    out = x.copy()
    t = np.arange(x.shape[0])
    for c in np.flatnonzero(~finite.all(axis=0)):
        ok = finite[:, c]
        if not ok.any():
            continue
        out[~ok, c] = np.interp(t[~ok], t[ok], x[ok, c])
    return out


def body_frame_positions(positions: np.ndarray, joint_set: JointSet, roles: tuple[str, ...]) -> np.ndarray:
    """Positions of ``roles`` in the take's body frame, scaled by torso length.

    Parameters
    ----------
    positions : ndarray, shape (n_frames, n_joints, 3)
        Metres, NaN where invalid.
    joint_set : JointSet
    roles : tuple of str
        Points to return (from :func:`point_roles`).

    Returns
    -------
    ndarray, shape (n_frames, len(roles), 3)
        Coordinates along (L, U, F) in torso lengths; NaN for roles the joint
        set lacks and for frames where a joint was lost.

    Raises
    ------
    FeatureError
        No frame has both shoulders and a torso axis.
    """
    idx = joint_set.canonical_indices()
    if "left_shoulder" not in idx or "right_shoulder" not in idx or "neck" not in idx:
        raise FeatureError(f"joint set {joint_set.name!r} lacks shoulders or neck")
    bottom = next((idx[r] for r in ("hip_center", "spine") if r in idx), None)
    top = idx["neck"]
    if bottom is None:
        if "head" not in idx:
            raise FeatureError(f"joint set {joint_set.name!r} has no torso axis")
        bottom, top = idx["neck"], idx["head"]
    side = positions[:, idx["left_shoulder"]] - positions[:, idx["right_shoulder"]]
    up = positions[:, top] - positions[:, bottom]
    with np.errstate(invalid="ignore"):
        up_len = np.linalg.norm(up, axis=1)
        side_len = np.linalg.norm(side, axis=1)
        ok = (up_len > 1e-6) & (side_len > 1e-6)  # False for NaN (a lost joint) and for zero-length axes
    if not ok.any():
        raise FeatureError("no frame with both shoulders and the torso tracked")
    side, up, up_len, side_len = side[ok], up[ok], up_len[ok], side_len[ok]
    L = (side / side_len[:, None]).mean(axis=0)
    L /= np.linalg.norm(L)
    U = (up / up_len[:, None]).mean(axis=0)
    U = U - (U @ L) * L
    U /= np.linalg.norm(U)
    F = np.cross(L, U)
    torso = float(np.median(up_len))
    origin = positions[ok, bottom].mean(axis=0)
    cols = point_indices(joint_set, roles)
    pts = np.full((positions.shape[0], len(roles), 3), np.nan)
    have = cols >= 0
    pts[:, have] = positions[:, cols[have]]
    rel = (pts - origin) / torso
    return np.stack([rel @ L, rel @ U, rel @ F], axis=-1)


def mirror_points(points: np.ndarray, roles: tuple[str, ...]) -> np.ndarray:
    """The mirror image of body-frame points (n, P, 3): left/right swapped, ``L`` negated."""
    order = [roles.index(mirror_name(r)) if mirror_name(r) in roles else i for i, r in enumerate(roles)]
    out = points[:, order].copy()
    out[..., 0] *= -1.0
    return out


def resample(x: np.ndarray, n: int = N_SAMPLES) -> np.ndarray:
    """Linear resampling of a sequence (frames on axis 0) to ``n`` evenly spaced samples."""
    m = x.shape[0]
    if m == 1:
        return np.repeat(x, n, axis=0)
    pos = np.linspace(0.0, m - 1.0, n)
    lo = np.minimum(pos.astype(int), m - 2)
    w = (pos - lo).reshape((n,) + (1,) * (x.ndim - 1))
    return x[lo] * (1.0 - w) + x[lo + 1] * w


def _fourier_pyramid(x: np.ndarray) -> list[np.ndarray]:
    # N_SAMPLES is a multiple of every level, so a level is one reshape and one FFT call.
    return [np.abs(np.fft.rfft(x.reshape(k, -1, x.shape[1]), axis=1)[:, :N_FOURIER]).ravel()
            for k in FOURIER_PYRAMID]


@functools.lru_cache(maxsize=8)
def _segments(n: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """(start rows, row counts) of the equal segments of every mean-pyramid level for ``n`` rows."""
    out = []
    for k in MEAN_PYRAMID:
        starts = (np.arange(k) * n) // k
        out.append((starts, np.diff(np.append(starts, n))[:, None].astype(float)))
    return tuple(out)


def _mean_pyramid(x: np.ndarray) -> list[np.ndarray]:
    return [(np.add.reduceat(x, starts, axis=0) / counts).ravel() for starts, counts in _segments(x.shape[0])]


@functools.lru_cache(maxsize=16)
def limb_pairs(roles: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Indices into ``roles`` of the (from, to) ends of every limb both of whose ends are present."""
    pairs = [(roles.index(a), roles.index(b)) for a, b in LIMBS if a in roles and b in roles]
    return np.array([p[0] for p in pairs], dtype=int), np.array([p[1] for p in pairs], dtype=int)


def take_points(clip: SkeletonClip, roles: tuple[str, ...]) -> np.ndarray:
    """Body-frame points of a clip with gaps filled, ready for :func:`descriptor`.

    Parameters
    ----------
    clip : SkeletonClip
    roles : tuple of str
        Points (:func:`point_roles` of the vocabulary's joint set).

    Returns
    -------
    ndarray, shape (n_frames, len(roles), 3)
        Torso lengths; roles the joint set lacks read 0.

    Raises
    ------
    FeatureError
        Fewer than 3 tracked frames, or no torso.
    """
    if int((~clip.lost_frames).sum()) < 3:
        raise FeatureError(f"{clip.source or 'take'}: fewer than 3 tracked frames")
    return window_points(clip.positions, clip.joint_set, roles)


def window_points(positions: np.ndarray, joint_set: JointSet, roles: tuple[str, ...]) -> np.ndarray:
    """:func:`body_frame_positions` with gaps filled over time and absent roles at 0, same shape."""
    pts = body_frame_positions(positions, joint_set, roles)
    n, p, _ = pts.shape
    pts = _fill_gaps(pts.reshape(n, p * 3)).reshape(n, p, 3)
    return np.nan_to_num(pts, nan=0.0)


def descriptor(points: np.ndarray, roles: tuple[str, ...]) -> np.ndarray:
    """Fixed-length descriptor of one take.

    Parameters
    ----------
    points : ndarray, shape (n_frames, len(roles), 3)
        From :func:`take_points` (any number of frames >= 2).
    roles : tuple of str

    Returns
    -------
    ndarray, shape (descriptor_size,)
        Fourier-pyramid magnitudes, mean pyramids of the signals and of their
        absolute velocities, and per-channel std, min and max, where the
        signals are the limb directions and the points.
    """
    a, b = limb_pairs(roles)
    pts = resample(points)                                      # (T, P, 3)
    d = pts[:, b] - pts[:, a]
    dirs = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-6)
    x = np.concatenate([dirs.reshape(N_SAMPLES, -1), pts.reshape(N_SAMPLES, -1)], axis=1)
    vel = np.abs(np.diff(x, axis=0)) * N_SAMPLES                # per unit of normalised time
    parts = _fourier_pyramid(x) + _mean_pyramid(x) + _mean_pyramid(vel)
    parts += [x.std(axis=0), x.min(axis=0), x.max(axis=0)]
    return np.concatenate(parts)
