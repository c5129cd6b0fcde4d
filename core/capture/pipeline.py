"""Skeleton clips -> human angles -> robot joint targets.

``clip_to_angles`` is the recorded-clip path: human angles, glitches
repaired, then zero-phase smoothing. Two methods give the arm angles:

* ``"geometric"`` (default for the human angles): the paper's per-frame
  geometry (Eq. 7-8, :mod:`core.capture.angles`), its pitch unwrapped over
  time: the human angles the docs define;
* ``"chain"``: the human reference arm chain solved against the person's
  upper-arm and forearm directions, least squares, continuous from frame to
  frame (:mod:`core.capture.chain`).

Robot joint targets (``clip_to_robot``) are solved on the robot's own arm
chains by default (:mod:`core.capture.retarget`).

:class:`~core.capture.live.LiveAngleTracker` is the live path (re-exported here).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from core.capture.angles import (COL, PHYSICAL_RANGES, PITCH_LOW, PITCH_UNWRAP_HIGH, PITCH_UNWRAP_LOW,
                                 positions_to_angles, unwrap_pitch_stacked)
from core.capture.chain import DEFAULT_CHAIN_SETTINGS, HUMAN_CHAINS, ChainSettings, arm_directions
from core.capture.cleanup import CleanupSettings, detect_glitches, fill_stacked, frame_step, gap_runs
from core.capture.filters import DEFAULT_CUTOFF_HZ, MIN_SMOOTH_RUN, smooth_series_inplace
from core.capture.live import LiveAngleTracker
from core.capture.segments import segment_medians
from core.robot import RobotProfile
from core.skeleton import SkeletonClip
from core.trajectory import HUMAN_ANGLES, JointTrajectory

#: Methods of the arm angles (see the module docstring).
METHODS = ("chain", "geometric")
_BOUNDED = {COL[n]: PHYSICAL_RANGES[n] for n in
            ("left_shoulder_pitch", "left_shoulder_roll", "left_elbow",
             "right_shoulder_pitch", "right_shoulder_roll", "right_elbow")}
_BOUNDED_COLS = list(_BOUNDED)
_BOUNDED_LO = np.array([lo for lo, _ in _BOUNDED.values()])
_BOUNDED_HI = np.array([hi for _, hi in _BOUNDED.values()])
_PITCH_COLS = [COL["left_shoulder_pitch"], COL["right_shoulder_pitch"]]


def clip_to_angles(clip: SkeletonClip, smooth: bool = True, repair: bool = True,
                   cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                   settings: CleanupSettings = CleanupSettings(), method: str = "geometric",
                   chain_settings: ChainSettings = DEFAULT_CHAIN_SETTINGS) -> JointTrajectory:
    """Human joint angles of a recorded clip.

    Parameters
    ----------
    clip : SkeletonClip
    smooth : bool
        Zero-phase Butterworth low-pass after repair (``cutoff_hz``).
    repair : bool
        Detect glitches (bone lengths, spikes that return) and interpolate
        them and short gaps of lost frames; flagged in ``repaired``.
    cutoff_hz : float
    settings : CleanupSettings
    method : {"chain", "geometric"}
        How the arm angles are found (see the module docstring).
    chain_settings : ChainSettings
        Continuity of the chain method.

    Returns
    -------
    JointTrajectory
        Columns :data:`HUMAN_ANGLES`, degrees; NaN and ``valid=False`` where
        lost (long gaps, head yaw without orientations). ``meta`` holds
        ``lost_frames`` (count in the source), ``repaired_frames`` (frames
        with any repaired angle) and ``method``.
    """
    return clips_to_angles([clip], smooth, repair, cutoff_hz, settings, method, chain_settings)[0]


def clips_to_angles(clips: Sequence[SkeletonClip], smooth: bool = True, repair: bool = True,
                    cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                    settings: CleanupSettings = CleanupSettings(), method: str = "geometric",
                    chain_settings: ChainSettings = DEFAULT_CHAIN_SETTINGS) -> list[JointTrajectory]:
    """:func:`clip_to_angles` over many clips, batched (same results).

    Clips of one joint set are stacked so the geometry and glitch detection
    run once over all their frames, and the smoothing filters equal-length
    series together: a folder of short clips would otherwise spend its time in
    per-call overhead.

    Parameters
    ----------
    clips : sequence of SkeletonClip
    smooth, repair, cutoff_hz, settings, method, chain_settings : as for :func:`clip_to_angles`

    Returns
    -------
    list of JointTrajectory
        One per clip, in order.
    """
    if method not in METHODS:
        raise ValueError(f"unknown angle method {method!r}; choose one of {', '.join(METHODS)}")
    out: list[JointTrajectory | None] = [None] * len(clips)
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(clips):
        if c.n_frames == 0:  # stacked arrays assume no empty segment
            out[i] = JointTrajectory(times=np.zeros(0), angles=np.zeros((0, len(HUMAN_ANGLES))),
                                     joints=HUMAN_ANGLES, source=c.source,
                                     meta={"lost_frames": 0, "repaired_frames": 0, "smoothed": bool(smooth),
                                           "cutoff_hz": float(cutoff_hz) if smooth else None, "method": method})
            continue
        groups.setdefault((c.joint_set.rig_key, c.orientations is not None), []).append(i)
    for members in groups.values():
        group = [clips[i] for i in members]
        for i, traj in zip(members, _group_to_angles(group, smooth, repair, cutoff_hz, settings, method,
                                                     chain_settings)):
            out[i] = traj
    return out  # type: ignore[return-value]


def _group_to_angles(group: list[SkeletonClip], smooth: bool, repair: bool, cutoff_hz: float,
                     settings: CleanupSettings, method: str = "chain",
                     chain_settings: ChainSettings = DEFAULT_CHAIN_SETTINGS) -> list[JointTrajectory]:
    """Clips sharing a joint set, stacked into one array for every stage."""
    lengths = np.array([c.n_frames for c in group])
    bounds = np.concatenate(([0], np.cumsum(lengths)))
    pos = group[0].positions if len(group) == 1 else np.concatenate([c.positions for c in group])
    times = group[0].times if len(group) == 1 else np.concatenate([c.times for c in group])
    ori = None
    if group[0].orientations is not None:
        ori = group[0].orientations if len(group) == 1 else np.concatenate([c.orientations for c in group])
    values = positions_to_angles(pos, group[0].joint_set, ori)
    if method == "chain":
        chain_arm_angles(pos, group[0].joint_set, times, bounds, values, chain_settings)
    else:
        _unwrap_pitch_columns(values, bounds)
    finite = np.isfinite(values)
    repaired = np.zeros(values.shape, dtype=bool)
    if repair and len(values):
        bad = detect_glitches(values, pos, group[0].joint_set, settings, bounds)
        if (bad | ~finite).any():
            values, repaired = fill_stacked(times, values, bad, bounds, settings.max_gap_s)
            if method != "chain":
                # Interpolation stays continuous; re-centre in case a whole turn was bridged.
                _unwrap_pitch_columns(values, bounds)
            finite = np.isfinite(values)
    if smooth and len(values):
        _smooth_group(group, values, finite, bounds, cutoff_hz)
        # Smoothing overshoots at hard bounds (a straight elbow reads -1; a
        # glitch folded back to the pitch limit rings past it): clip to them.
        if method == "chain":
            _clip_roll_and_elbow(values)
        else:
            values[:, _BOUNDED_COLS] = np.clip(values[:, _BOUNDED_COLS], _BOUNDED_LO, _BOUNDED_HI)
    if method == "chain" and len(values):
        # The chain's pitch is continuous (it may pass a whole turn); only now is it named in
        # the range a clip's pitch is reported in, by whole turns (the same arm pose).
        values[:, _PITCH_COLS] = fold_pitch(values[:, _PITCH_COLS])
    result = []
    for k, c in enumerate(group):
        a, b = bounds[k], bounds[k + 1]
        fixed = repaired[a:b]
        result.append(JointTrajectory(
            times=c.times.copy(), angles=values[a:b], joints=HUMAN_ANGLES, valid=finite[a:b],
            repaired=fixed, source=c.source,
            meta={"lost_frames": int(c.lost_frames.sum()), "repaired_frames": int(fixed.any(axis=1).sum()),
                  "smoothed": bool(smooth), "cutoff_hz": float(cutoff_hz) if smooth else None,
                  "method": method}))
    return result


def chain_arm_angles(positions: np.ndarray, joint_set, times: np.ndarray, bounds: np.ndarray, values: np.ndarray,
                     chain_settings: ChainSettings = DEFAULT_CHAIN_SETTINGS) -> None:
    """Replace the arm columns of ``values`` (n, len(HUMAN_ANGLES)) by the human chain's solution, in place.

    Each stacked clip (``bounds``) is solved frame after frame from its start;
    its pitch is then shifted by whole turns so that its median lies in the
    single-frame range ``[PITCH_LOW, PITCH_LOW + 360)``.
    """
    if not len(values):
        return
    starts = np.zeros(len(values), dtype=bool)
    starts[bounds[:-1]] = True
    for side, (up, fore) in arm_directions(positions, joint_set).items():
        q, _ = HUMAN_CHAINS[side].solve_sequence(up, fore, times, starts, chain_settings)
        for k, name in enumerate(HUMAN_CHAINS[side].joints):
            values[:, COL[name]] = q[:, k]
    p = values[:, _PITCH_COLS]
    med = np.repeat(segment_medians(p, bounds), np.diff(bounds), axis=0)
    with np.errstate(invalid="ignore"):
        values[:, _PITCH_COLS] = p - 360.0 * np.floor((np.where(np.isfinite(med), med, PITCH_LOW) - PITCH_LOW) / 360.0)


def fold_pitch(pitch: np.ndarray) -> np.ndarray:
    """Pitch by whole turns into ``[PITCH_UNWRAP_LOW, PITCH_UNWRAP_HIGH)`` (the same arm pose), any shape."""
    with np.errstate(invalid="ignore"):
        high = pitch >= PITCH_UNWRAP_HIGH
        low = pitch < PITCH_UNWRAP_LOW
        out = np.where(high, pitch - 360.0 * np.ceil((pitch - PITCH_UNWRAP_HIGH + 1e-9) / 360.0), pitch)
        return np.where(low, out + 360.0 * np.ceil((PITCH_UNWRAP_LOW - out) / 360.0), out)


def _clip_roll_and_elbow(values: np.ndarray) -> None:
    for name in ("left_shoulder_roll", "right_shoulder_roll", "left_elbow", "right_elbow"):
        lo, hi = PHYSICAL_RANGES[name]
        values[:, COL[name]] = np.clip(values[:, COL[name]], lo, hi)


def _unwrap_pitch_columns(values: np.ndarray, bounds: np.ndarray) -> None:
    """Unwrap the pitch columns of the stacked clips over time, in place."""
    if len(values):
        values[:, _PITCH_COLS] = unwrap_pitch_stacked(values[:, _PITCH_COLS], bounds)


def _smooth_group(group: list[SkeletonClip], values: np.ndarray, finite: np.ndarray, bounds: np.ndarray,
                  cutoff_hz: float) -> None:
    """Zero-phase smoothing of every valid run of every clip, in place."""
    wn_clip = np.array([cutoff_hz * 2.0 * frame_step(c.times) if c.n_frames > 1 else 1.0 for c in group])
    full = np.add.reduceat(finite.astype(np.int64), bounds[:-1], axis=0) == np.diff(bounds)[:, None]
    clip_idx, cols = np.nonzero(full & (np.diff(bounds) >= MIN_SMOOTH_RUN)[:, None])
    starts, lengths = bounds[clip_idx], np.diff(bounds)[clip_idx]
    extra: list[tuple[int, int, int, float]] = []
    for k, col in zip(*np.nonzero(~full & (np.add.reduceat(finite, bounds[:-1], axis=0) > 0))):
        a = bounds[k]
        for start, stop in gap_runs(finite[a:bounds[k + 1], col]):
            if stop - start >= MIN_SMOOTH_RUN:
                extra.append((a + start, stop - start, int(col), wn_clip[k]))
    wn = wn_clip[clip_idx]
    if extra:
        e = np.array(extra)
        starts = np.concatenate([starts, e[:, 0].astype(np.int64)])
        lengths = np.concatenate([lengths, e[:, 1].astype(np.int64)])
        cols = np.concatenate([cols, e[:, 2].astype(np.int64)])
        wn = np.concatenate([wn, e[:, 3]])
    keep = wn < 1.0  # a cutoff above Nyquist removes nothing
    smooth_series_inplace(values, starts[keep], lengths[keep], cols[keep], wn[keep])


def clip_to_robot(clip: SkeletonClip, profile: RobotProfile | str = "bioloid", smooth: bool = True,
                  repair: bool = True, method: str | None = None,
                  cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> JointTrajectory:
    """Robot joint targets of a recorded clip: :func:`core.capture.retarget.clip_to_robot`."""
    from core.capture.retarget import clip_to_robot as to_robot

    return to_robot(clip, profile, smooth=smooth, repair=repair, method=method, cutoff_hz=cutoff_hz)


__all__ = ["clip_to_angles", "clips_to_angles", "clip_to_robot", "LiveAngleTracker"]
