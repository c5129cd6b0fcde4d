"""Tracker-glitch detection and repair on joint-angle series.

Two kinds of evidence mark a sample as a glitch:

* **Bone lengths.** A rigid limb cannot change length. Per frame the upper
  arms, forearms and shoulder width are compared with the clip's medians; a
  bone off by more than ``bone_tolerance`` (relative) poisons the angles that
  use it (the shoulder line poisons all, as it defines the torso frame). A
  tracker that lost the wrist often drops it near the elbow or throws it away
  along the arm, which shows up here as a forearm changing length.
* **Spikes that return.** A run of 1..``max_spike`` samples that departs from
  the straight line between its neighbours by more than ``spike_deg`` while the
  neighbours agree with each other (within half of that) is not motion: a
  real movement that fast does not come straight back within 1-3 frames.
  Fitted skeletons with fixed bone lengths (MSR Action3D) show glitches only
  this way.

Glitched samples and lost frames are then filled by linear interpolation when
the gap is at most ``max_gap_s`` long (flagged in ``repaired``); longer gaps
stay invalid (NaN). Gaps touching the clip's start or end are held at the
nearest valid value under the same length rule. Every step works on many
clips stacked in one array (``bounds`` gives their frame offsets).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.capture.angles import ANGLE_JOINTS, COL
from core.capture.segments import segment_medians
from core.skeleton import JointSet
from core.trajectory import HUMAN_ANGLES

#: Bones checked for length changes, as canonical joint pairs.
CHECKED_BONES: tuple[tuple[str, str], ...] = (
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("left_shoulder", "right_shoulder"),
)


@dataclass(frozen=True)
class CleanupSettings:
    """Thresholds of glitch detection and gap filling.

    Attributes
    ----------
    bone_tolerance : float
        Relative deviation from the clip's median bone length that marks a glitch.
    spike_deg : float
        Departure (degrees) from the neighbours' chord that makes a spike.
    max_spike : int
        Longest spike (samples) that counts as a glitch that returns.
    max_gap_s : float
        Longest gap (seconds) filled by interpolation.
    """

    bone_tolerance: float = 0.35
    spike_deg: float = 40.0
    max_spike: int = 3
    max_gap_s: float = 0.34


def bone_lengths(positions: np.ndarray, joint_set: JointSet) -> np.ndarray:
    """Lengths of :data:`CHECKED_BONES` per frame.

    Parameters
    ----------
    positions : ndarray, shape (n_frames, n_joints, 3)
    joint_set : JointSet

    Returns
    -------
    ndarray, shape (n_frames, len(CHECKED_BONES))
        Metres; NaN where a joint is invalid.
    """
    idx = joint_set.canonical_indices()
    a = [idx[p] for p, _ in CHECKED_BONES]
    b = [idx[c] for _, c in CHECKED_BONES]
    return np.linalg.norm(positions[:, b] - positions[:, a], axis=-1)


def bone_glitches(positions: np.ndarray, joint_set: JointSet, tolerance: float,
                  bounds: np.ndarray | None = None) -> np.ndarray:
    """Angle samples poisoned by a bone whose length is off its clip's median.

    Parameters
    ----------
    positions : ndarray, shape (n_frames, n_joints, 3)
    joint_set : JointSet
    tolerance : float
        Relative deviation that marks a glitch.
    bounds : ndarray of int, shape (n_clips + 1,), optional
        Frame offsets of clips stacked in ``positions`` (each gets its own
        medians); default: one clip.

    Returns
    -------
    ndarray of bool, shape (n_frames, len(HUMAN_ANGLES))
    """
    lengths = bone_lengths(positions, joint_set)
    n = positions.shape[0]
    out = np.zeros((n, len(HUMAN_ANGLES)), dtype=bool)
    if bounds is None:
        bounds = np.array([0, n])
    counts = np.diff(bounds)
    median = np.repeat(segment_medians(lengths, bounds), counts, axis=0)
    median[np.repeat(counts < 3, counts)] = np.nan  # too short to know the bone
    with np.errstate(invalid="ignore"):
        bad = np.abs(lengths - median) > tolerance * median
    for k, (p, c) in enumerate(CHECKED_BONES):
        if not bad[:, k].any():
            continue
        for name, joints in ANGLE_JOINTS.items():
            # The shoulder line defines the torso frame, so it poisons every angle.
            if (p, c) == ("left_shoulder", "right_shoulder") or (p in joints and c in joints):
                out[:, COL[name]] |= bad[:, k]
    return out


def spike_glitches(angles: np.ndarray, spike_deg: float, max_spike: int,
                   segment: np.ndarray | None = None) -> np.ndarray:
    """Runs of 1..max_spike samples that jump away and come back.

    Parameters
    ----------
    angles : ndarray, shape (n_frames, n_cols)
        Degrees (pitch already unwrapped); NaN samples are never flagged.
    spike_deg, max_spike : as in :class:`CleanupSettings`
    segment : ndarray of int, shape (n_frames,), optional
        Clip number of each frame when several clips are stacked: a spike's
        neighbours must lie in the same clip.

    Returns
    -------
    ndarray of bool, shape (n_frames, n_cols)
    """
    n = angles.shape[0]
    out = np.zeros(angles.shape, dtype=bool)
    for k in range(1, max_spike + 1):
        if n < k + 2:
            break
        before = angles[: n - k - 1]
        after = angles[k + 1:]
        with np.errstate(invalid="ignore"):
            run_ok = np.abs(after - before) < 0.5 * spike_deg
            if segment is not None:
                run_ok &= (segment[: n - k - 1] == segment[k + 1:])[:, None]
            departs = run_ok.copy()
            for j in range(k):
                t = (j + 1) / (k + 1)
                chord = before + t * (after - before)
                departs &= np.abs(angles[1 + j: n - k + j] - chord) > spike_deg
        for j in range(k):
            out[1 + j: n - k + j] |= departs
    return out


def frame_step(times: np.ndarray) -> float:
    """Typical frame interval (seconds): the mean step (0 for fewer than 2 frames)."""
    n = times.shape[0]
    return float((times[-1] - times[0]) / (n - 1)) if n > 1 else 0.0


def gap_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open [start, stop) runs where ``mask`` (shape (n,)) is True."""
    m = np.concatenate(([False], mask, [False]))
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def fill_gaps(times: np.ndarray, values: np.ndarray, bad: np.ndarray,
              max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate short gaps of one series (see :func:`fill_stacked`).

    Parameters
    ----------
    times : ndarray, shape (n,)
    values : ndarray, shape (n,)
    bad : ndarray of bool, shape (n,)
        Samples to replace (lost or glitched).
    max_gap_s : float

    Returns
    -------
    values, filled : ndarray, shape (n,)
        New values (NaN in gaps left open) and the mask of filled samples.
    """
    out, filled = fill_stacked(times, values[:, None], bad[:, None], np.array([0, len(values)]), max_gap_s)
    return out[:, 0], filled[:, 0]


def fill_stacked(times: np.ndarray, values: np.ndarray, bad: np.ndarray, bounds: np.ndarray,
                 max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Fill short gaps of every column of every stacked clip at once.

    A gap between two good samples is interpolated linearly when its span
    (between those samples, less one frame step) is at most ``max_gap_s``; a
    gap at a clip's start or end is held at the nearest good value when its
    own length is at most ``max_gap_s``. Other bad samples become NaN.

    Parameters
    ----------
    times : ndarray, shape (n,)
        Each clip's times, stacked.
    values : ndarray, shape (n, k)
    bad : ndarray of bool, shape (n, k)
        Glitched samples; non-finite samples are bad too.
    bounds : ndarray of int, shape (n_clips + 1,)
        Frame offsets of the clips.
    max_gap_s : float

    Returns
    -------
    values, filled : ndarray, shape (n, k)
    """
    n = values.shape[0]
    good = ~bad & np.isfinite(values)
    out = np.where(good, values, np.nan)
    filled = np.zeros(values.shape, dtype=bool)
    if n == 0 or good.all():
        return out, filled
    bounds = np.asarray(bounds)
    lengths = np.diff(bounds)
    first, last = times[bounds[:-1]], times[np.maximum(bounds[1:] - 1, bounds[:-1])]
    step = np.repeat(np.where(lengths > 1, (last - first) / np.maximum(lengths - 1, 1), 0.0), lengths)[:, None]
    seg_start = np.repeat(bounds[:-1], lengths)[:, None]
    seg_end = np.repeat(bounds[1:], lengths)[:, None]
    row = np.arange(n)[:, None]
    prev = np.maximum.accumulate(np.where(good, row, -1), axis=0)
    nxt = np.minimum.accumulate(np.where(good, row, n)[::-1], axis=0)[::-1]
    has_prev, has_next = prev >= seg_start, nxt < seg_end
    pc, nc = np.clip(prev, 0, n - 1), np.clip(nxt, 0, n - 1)
    tp, tn = times[pc], times[nc]
    vp, vn = np.take_along_axis(values, pc, axis=0), np.take_along_axis(values, nc, axis=0)
    limit = max_gap_s + 1e-9
    target = ~good
    interior = target & has_prev & has_next & (tn - tp - step <= limit)
    lead = target & ~has_prev & has_next & ((nc - seg_start) * step <= limit)
    trail = target & has_prev & ~has_next & ((seg_end - 1 - pc) * step <= limit)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = (times[:, None] - tp) / (tn - tp)
    out = np.where(interior, vp + w * (vn - vp), out)
    out = np.where(lead, vn, out)
    out = np.where(trail, vp, out)
    return out, interior | lead | trail


def detect_glitches(angles: np.ndarray, positions: np.ndarray | None, joint_set: JointSet | None,
                    settings: CleanupSettings = CleanupSettings(),
                    bounds: np.ndarray | None = None) -> np.ndarray:
    """Glitch mask from both kinds of evidence (spikes, bone lengths).

    Parameters
    ----------
    angles : ndarray, shape (n_frames, n_cols)
        Raw angles, pitch unwrapped.
    positions : ndarray, shape (n_frames, n_joints, 3), optional
        For the bone-length check (skipped when ``None``).
    joint_set : JointSet, optional
    settings : CleanupSettings
    bounds : ndarray of int, shape (n_clips + 1,), optional
        Frame offsets when several clips are stacked.

    Returns
    -------
    ndarray of bool, shape (n_frames, n_cols)
    """
    segment = None
    if bounds is not None and len(bounds) > 2:
        segment = np.repeat(np.arange(len(bounds) - 1), np.diff(bounds))
    glitch = spike_glitches(angles, settings.spike_deg, settings.max_spike, segment)
    if positions is not None and joint_set is not None:
        glitch |= bone_glitches(positions, joint_set, settings.bone_tolerance, bounds)
    return glitch


def fill_bad(times: np.ndarray, angles: np.ndarray, bad: np.ndarray,
             max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Replace bad samples of one clip by interpolation (short gaps) or NaN.

    Parameters
    ----------
    times : ndarray, shape (n_frames,)
    angles : ndarray, shape (n_frames, n_cols)
    bad : ndarray of bool, shape (n_frames, n_cols)
        Glitched samples; non-finite samples are bad too.
    max_gap_s : float

    Returns
    -------
    angles, repaired : ndarray, shape (n_frames, n_cols)
    """
    return fill_stacked(times, angles, bad, np.array([0, angles.shape[0]]), max_gap_s)


def repair_angles(times: np.ndarray, angles: np.ndarray, positions: np.ndarray | None,
                  joint_set: JointSet | None,
                  settings: CleanupSettings = CleanupSettings()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Detect glitches and fill short gaps of one clip, column by column.

    Parameters
    ----------
    times : ndarray, shape (n_frames,)
    angles : ndarray, shape (n_frames, len(HUMAN_ANGLES))
        Raw angles (pitch unwrapped); NaN where lost.
    positions : ndarray, shape (n_frames, n_joints, 3), optional
        For the bone-length check (skipped when ``None``).
    joint_set : JointSet, optional
    settings : CleanupSettings

    Returns
    -------
    angles : ndarray, shape (n_frames, n_cols)
        Repaired; NaN where still invalid.
    valid : ndarray of bool, shape (n_frames, n_cols)
    repaired : ndarray of bool, shape (n_frames, n_cols)
    """
    glitch = detect_glitches(angles, positions, joint_set, settings)
    out, repaired = fill_bad(times, angles, glitch, settings.max_gap_s)
    return out, np.isfinite(out), repaired
