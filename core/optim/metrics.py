"""Learning metrics exactly as ``docs/metrics.md`` (shared) defines them.

* rollout: the learned model integrated forward from its initial state
  (:func:`core.upg.rollout.rollout_motion`), sampled at the clip's times;
* NRMSE% = 100 * RMSE(rollout - demonstration) / range(demonstration), over
  the valid samples of the joint only;
* converged: NRMSE% <= 5; convergence rate: share of scored trajectories that
  converged (%); mean and median NRMSE% over scored trajectories.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion

CONVERGED_NRMSE = 5.0
#: Band (Hz) of the waving that the rhythm share measures: what a human waves, claps or drums at.
RHYTHM_BAND_HZ = (0.5, 3.0)
#: MSR Action3D actions that are rhythmic (high arm wave, horizontal arm wave, hammer, draw circle,
#: hand clap, two hand wave, side boxing): their scored joints give the rhythm-share median.
RHYTHMIC_ACTIONS = (1, 2, 3, 9, 10, 11, 12)


def nrmse_percent(prediction: np.ndarray, target: np.ndarray, valid: np.ndarray | None = None) -> float:
    """100 * RMSE / range of the target, over valid samples.

    Parameters
    ----------
    prediction, target : ndarray, shape (n,)
    valid : ndarray of bool, shape (n,), optional

    Returns
    -------
    float
        NaN if fewer than 1 valid sample; ``inf`` if the target range is 0 and the error is not.
    """
    prediction = np.asarray(prediction, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if valid is None:
        valid = np.isfinite(target)
    valid = np.asarray(valid, dtype=bool)
    if not valid.any():
        return float("nan")
    t, p = target[valid], prediction[valid]
    rmse = float(np.sqrt(np.mean((p - t) ** 2)))
    rng = float(t.max() - t.min())
    if rng == 0.0:
        return 0.0 if rmse == 0.0 else float("inf")
    return 100.0 * rmse / rng


def bandpass(values: np.ndarray, times: np.ndarray, valid: np.ndarray | None = None,
             band_hz: tuple[float, float] = RHYTHM_BAND_HZ) -> np.ndarray:
    """Zero-phase band-pass (2nd-order Butterworth, forward and backward) of sampled signals.

    Invalid samples are first filled by linear interpolation from the valid
    ones (so a lost frame does not ring through the filter).

    Parameters
    ----------
    values : ndarray, shape (n,) or (n, G)
        Samples (G signals sharing the times).
    times : ndarray, shape (n,)
        Sample times (s, about uniform).
    valid : ndarray of bool, shape of ``values``, optional
    band_hz : (float, float)
        Pass band; the upper edge is clipped below the Nyquist frequency.

    Returns
    -------
    ndarray, shape of ``values``
        A signal with fewer than 2 valid samples (or a clip under 8 samples) gives zeros.
    """
    from scipy.signal import sosfiltfilt

    values = np.asarray(values, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    valid = np.isfinite(values) if valid is None else np.asarray(valid, bool) & np.isfinite(values)
    cols, ok = values.reshape(len(times), -1), valid.reshape(len(times), -1)
    filled = np.zeros_like(cols)
    for g in range(cols.shape[1]):
        if ok[:, g].sum() >= 2:
            filled[:, g] = np.interp(times, times[ok[:, g]], cols[ok[:, g], g])
    if len(times) < 8:
        return np.zeros_like(values)
    fs = 1.0 / float(np.median(np.diff(times)))
    sos = _band_sos(round(fs, 6), float(band_hz[0]), float(min(band_hz[1], 0.45 * fs)))
    out = sosfiltfilt(sos, filled - filled.mean(axis=0), axis=0, padlen=min(len(times) - 1, 3 * (2 * len(sos) + 1)))
    out[:, ok.sum(axis=0) < 2] = 0.0
    return out.reshape(values.shape)


@lru_cache(maxsize=32)
def _band_sos(fs: float, low: float, high: float) -> np.ndarray:
    """2nd-order Butterworth band-pass sections (designed once per rate and band)."""
    from scipy.signal import butter

    return butter(2, [low, high], btype="band", fs=fs, output="sos")


def waving(demo: np.ndarray, times: np.ndarray, valid: np.ndarray | None = None,
           band_hz: tuple[float, float] = RHYTHM_BAND_HZ) -> np.ndarray:
    """The waving of a demonstration: its posture removed, then band-passed; shape (n,).

    The posture is the running median over one period of the demonstration's
    dominant frequency in the band (a median keeps the steps of a raise and a
    lower and removes an oscillation), so a raise does not ring through the
    band-pass as if it were waving. Model-free: it does not depend on what a
    learner did.
    """
    from scipy.ndimage import median_filter

    demo = np.asarray(demo, dtype=np.float64)
    valid = np.isfinite(demo) if valid is None else np.asarray(valid, bool) & np.isfinite(demo)
    if valid.sum() < 8:
        return np.zeros_like(demo)
    filled = np.interp(times, times[valid], demo[valid])
    band = bandpass(filled, times, None, band_hz)
    fs = 1.0 / float(np.median(np.diff(times)))
    spec = np.abs(np.fft.rfft(band * np.hanning(band.size), 8 * band.size))
    freqs = np.fft.rfftfreq(8 * band.size, 1.0 / fs)
    inside = (freqs >= band_hz[0]) & (freqs <= band_hz[1])
    if not inside.any() or not np.any(spec[inside] > 0):
        return band
    f0 = float(freqs[inside][int(np.argmax(spec[inside]))])
    width = max(3, int(round(fs / f0)) | 1)                       # one period, odd
    posture = median_filter(filled, size=width, mode="nearest")
    return bandpass(filled - posture, times, None, band_hz)


def rhythm_share(demo: np.ndarray, oscillator_part: np.ndarray, times: np.ndarray,
                 valid: np.ndarray | None = None, band_hz: tuple[float, float] = RHYTHM_BAND_HZ) -> float:
    """Share of the demonstration's waving that the oscillator part carries.

    ``1 - var(wave - osc) / var(wave)`` over valid samples, with ``wave`` the
    demonstration's :func:`waving` (posture removed by a running median over
    one period, then band-passed) and ``osc`` the oscillators' contribution to
    the rollout (rollout minus the rollout with every amplitude 0). 1: the
    oscillators carry all the waving; 0: none of it (or as much wrong as
    right); negative: they add motion that is not there.

    (Until December 2026 ``wave`` was the band-passed demonstration itself; a
    raise of 100 degrees rings through a 0.5-3 Hz band-pass with more energy
    than a wave of 20, so that share judged the posture changes, which are the
    goals' job, not the rhythm. :func:`rhythm_share_bandpassed` keeps that form.)

    Parameters
    ----------
    demo, oscillator_part, times : ndarray, shape (n,)
    valid : ndarray of bool, shape (n,), optional
    band_hz : (float, float)

    Returns
    -------
    float
        NaN when the demonstration has no waving.
    """
    demo = np.asarray(demo, dtype=np.float64)
    valid = np.isfinite(demo) if valid is None else np.asarray(valid, bool) & np.isfinite(demo)
    if valid.sum() < 2:
        return float("nan")
    wave = waving(demo, times, valid, band_hz)[valid]
    total = float(np.var(wave))
    if total <= 1e-12:
        return float("nan")
    return 1.0 - float(np.var(wave - np.asarray(oscillator_part, np.float64)[valid])) / total


def rhythm_share_bandpassed(demo: np.ndarray, oscillator_part: np.ndarray, times: np.ndarray,
                            valid: np.ndarray | None = None, band_hz: tuple[float, float] = RHYTHM_BAND_HZ) -> float:
    """The earlier form of :func:`rhythm_share`: against the band-passed demonstration, posture changes included."""
    demo = np.asarray(demo, dtype=np.float64)
    valid = np.isfinite(demo) if valid is None else np.asarray(valid, bool) & np.isfinite(demo)
    wave = bandpass(demo, times, valid, band_hz)[valid]
    total = float(np.var(wave))
    if valid.sum() < 2 or total <= 1e-12:
        return float("nan")
    return 1.0 - float(np.var(wave - np.asarray(oscillator_part, np.float64)[valid])) / total


def oscillator_part(motion: LearnedMotion, times: np.ndarray) -> np.ndarray:
    """The oscillators' contribution to the rollout, shape (n_times, n_joints).

    Rollout minus the rollout of the same motion with every amplitude 0 (the
    discrete part does not depend on the oscillators, so this is exact).
    """
    import copy

    from core.upg.rollout import rollout_motion

    silent = copy.deepcopy(motion)
    for joint in silent.joints:
        joint.rhythmic.amplitudes[...] = 0.0
    return rollout_motion(motion, times, motion.dt) - rollout_motion(silent, times, motion.dt)


@dataclass
class JointScore:
    """One scored trajectory (joint of a clip).

    ``rhythm_share`` is :func:`rhythm_share` of the joint (NaN unless asked for).
    """

    joint: str
    nrmse: float
    range_deg: float
    rhythm_share: float = float("nan")

    @property
    def converged(self) -> bool:
        return bool(self.nrmse <= CONVERGED_NRMSE)


def score_motion(motion: LearnedMotion, trajectories: JointTrajectory, min_range_deg: float = 10.0,
                 with_rhythm: bool = False) -> list[JointScore]:
    """Roll the motion out and score each moving joint of the demonstration.

    Parameters
    ----------
    motion : LearnedMotion
    trajectories : JointTrajectory
        The demonstration, shape (n_frames, n_joints), degrees.
    min_range_deg : float
        Joints whose valid samples span less are not scored.
    with_rhythm : bool
        Also compute each joint's :func:`rhythm_share` (one more rollout).

    Returns
    -------
    list of JointScore
        One per scored joint; a scored joint missing from the motion gets NRMSE inf.
    """
    from core.upg.rollout import rollout_motion

    times = trajectories.times - trajectories.times[0]
    out = rollout_motion(motion, times, motion.dt)
    osc = oscillator_part(motion, times) if with_rhythm else None
    names = motion.joint_names
    scores = []
    for k, name in enumerate(trajectories.joints):
        valid = trajectories.valid[:, k] & np.isfinite(trajectories.angles[:, k])
        if valid.sum() < 2:
            continue
        target = trajectories.angles[:, k]
        rng = float(target[valid].max() - target[valid].min())
        if rng < min_range_deg:
            continue
        if name not in names:
            scores.append(JointScore(name, float("inf"), rng))
            continue
        col = names.index(name)
        share = rhythm_share(target, osc[:, col], times, valid) if osc is not None else float("nan")
        scores.append(JointScore(name, nrmse_percent(out[:, col], target, valid), rng, share))
    return scores


def playback_excess(motion: LearnedMotion, trajectories: JointTrajectory, max_speed_dps: dict[str, float],
                    min_range_deg: float = 10.0, dt: float = 0.01) -> dict[str, tuple[float, float]]:
    """What the motion does between the demonstration's samples, played at the robot's rate.

    The reproduction score looks at the samples only (15 fps on MSR); the
    robot plays every ``dt``. Per scored joint: how far the rollout leaves the
    range the performer showed (% of that range, at least ``min_range_deg``),
    and the share of ticks (%) faster than the joint's speed limit (the safety
    layer would clamp them, and the robot lag the motion).

    Parameters
    ----------
    motion : LearnedMotion
    trajectories : JointTrajectory
        The demonstration, shape (n_frames, n_joints), degrees.
    max_speed_dps : dict of str to float
        The robot's speed limit per joint (joints without one are not checked for speed).

    Returns
    -------
    dict of str to (float, float)
        ``joint -> (beyond_range_pct, overspeed_ticks_pct)``.
    """
    from core.upg.rollout import rollout_motion

    fine = np.arange(0.0, motion.duration, dt)
    if fine.size < 2:
        return {}
    out = rollout_motion(motion, fine, motion.dt)
    speed = np.abs(np.diff(out, axis=0)) / dt
    beyond = beyond_range(out, motion.joint_names, trajectories, min_range_deg)
    result = {}
    for name, pct in beyond.items():
        col = motion.joint_names.index(name)
        limit = max_speed_dps.get(name)
        over = float(np.mean(speed[:, col] > limit * (1 + 1e-6))) if limit else 0.0
        result[name] = (pct, 100.0 * over)
    return result


def beyond_range(out: np.ndarray, names, trajectories: JointTrajectory, min_range_deg: float = 10.0) -> dict:
    """How far played joint angles leave the range the performer showed, per scored joint (% of that range).

    Parameters
    ----------
    out : ndarray, shape (n_ticks, len(names))
        Played angles (deg).
    names : sequence of str
        The joints of ``out``'s columns.
    trajectories : JointTrajectory
        The demonstration; joints spanning under ``min_range_deg`` are not scored.
    """
    names = list(names)
    result = {}
    for k, name in enumerate(trajectories.joints):
        valid = trajectories.valid[:, k] & np.isfinite(trajectories.angles[:, k])
        if valid.sum() < 2 or name not in names:
            continue
        seen = trajectories.angles[valid, k]
        span = float(np.ptp(seen))
        if span < min_range_deg:
            continue
        col = out[:, names.index(name)]
        beyond = max(0.0, float(col.max() - seen.max()), float(seen.min() - col.min()))
        result[name] = 100.0 * beyond / max(span, min_range_deg)
    return result


#: How long :func:`held_excess` holds a loop (s): long past any settling of the lags.
HOLD_SECONDS = 10.0


def held_excess(motion: LearnedMotion, trajectories: JointTrajectory, min_range_deg: float = 10.0,
                hold_s: float = HOLD_SECONDS, dt: float = 0.01) -> dict[str, float]:
    """How far a motion's held loop takes each scored joint beyond the range the performer showed.

    Played by :class:`core.upg.player.MotionPlayer` (the object ``play --sustain``
    and the control room's Hold use) with the loop held: the intro, then
    ``hold_s`` seconds held; the last 5 s are compared with the demonstration's
    range (% of that range, at least ``min_range_deg``). A motion without a loop
    gives an empty dict.

    Parameters
    ----------
    motion : LearnedMotion
    trajectories : JointTrajectory
        The demonstration, shape (n_frames, n_joints), degrees.

    Returns
    -------
    dict of str to float
        ``joint -> held_beyond_range_pct``.
    """
    from core.upg.held import held_output

    if not motion.has_loop:
        return {}
    steps = int(round((float(motion.duration) + hold_s) / dt))
    out = held_output(motion, dt * np.arange(steps + 1))[-int(round(min(5.0, hold_s) / dt)):]
    return beyond_range(out, motion.joint_names, trajectories, min_range_deg)


def summarize(nrmse: list[float] | np.ndarray, train_times_s: list[float] | np.ndarray) -> dict:
    """Table 1 figures from per-trajectory NRMSE% and per-clip training times.

    Parameters
    ----------
    nrmse : sequence of float, length n_trajectories
    train_times_s : sequence of float, length n_clips

    Returns
    -------
    dict
        ``n_trajectories``, ``convergence_rate`` (%), ``mean_nrmse``, ``median_nrmse`` (%),
        ``train_time_median_s``, ``train_time_total_s``.
    """
    e = np.asarray(nrmse, dtype=np.float64)
    t = np.asarray(train_times_s, dtype=np.float64)
    n = int(e.size)
    return {
        "n_trajectories": n,
        "convergence_rate": float(100.0 * np.mean(e <= CONVERGED_NRMSE)) if n else float("nan"),
        "mean_nrmse": float(np.mean(e)) if n else float("nan"),
        "median_nrmse": float(np.median(e)) if n else float("nan"),
        "train_time_median_s": float(np.median(t)) if t.size else float("nan"),
        "train_time_total_s": float(np.sum(t)),
    }
