"""Continuation: does a learned motion keep the rhythm it was shown? (shared ``metrics.md``, "Continuation")

A learner sees only the first ``train_fraction`` of a clip. Its motion is
rolled out (integrated from its initial state, no looping, no access to the
rest of the clip) over the whole clip, and every scored joint (range >= 10
degrees over the *whole* clip) is judged in the window from ``train_fraction``
to ``window_end`` of the clip:

* raw NRMSE% (RMSE over the whole clip's range);
* phase-aligned NRMSE%: the smallest NRMSE% over shifts of the rollout by up
  to half a period of the demonstration's dominant frequency in the window;
* for joints still moving in the window (std >= 3 degrees): amplitude ratio
  ``std(rollout) / std(demo)``, frequency ratio of the dominant frequencies
  (0.3-5 Hz, Hann window, zero-padded FFT) and "rhythm kept" (amplitude
  ratio in [0.7, 1.4] and frequency within 10 %);
* offset error ``|mean(rollout) - mean(demo)|`` in the window, % of range.

The three baselines of metrics.md (hold, repeat the last period, a shared-
frequency Fourier series) are predictors of the same interface: they take the
training part and return the prediction at every time of the clip.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.trajectory import JointTrajectory

#: Joints scored: range over the whole clip at least this (degrees).
MIN_RANGE_DEG = 10.0
#: Joints whose window std is below this (degrees) are not "still moving": no rhythm figures.
MOVING_STD_DEG = 3.0
#: Band of the dominant-frequency search (Hz).
DOMINANT_BAND_HZ = (0.3, 5.0)
#: Rhythm kept: amplitude ratio inside this interval ...
AMPLITUDE_KEPT = (0.7, 1.4)
#: ... and the dominant frequency within this relative error.
FREQUENCY_KEPT = 0.10
#: Baselines: period / frequency search band (Hz).
BASELINE_BAND_HZ = (0.4, 4.0)
#: Fourier baseline: harmonics per joint, and the share of the training part it is fitted to (the last one).
FOURIER_HARMONICS = 3
FOURIER_FIT_SHARE = 0.6


@dataclass
class Split:
    """One clip cut for the protocol.

    Attributes
    ----------
    trajectory : JointTrajectory
        The whole clip (robot joints, degrees), shape (n, J).
    n_train : int
        Frames the learner sees: ``trajectory.times[:n_train]``.
    window : slice
        Frames scored.
    scored : list of int
        Column indices of the scored joints.
    """

    trajectory: JointTrajectory
    n_train: int
    window: slice
    scored: list[int]

    @property
    def times(self) -> np.ndarray:
        """Seconds from the first frame, shape (n,)."""
        return self.trajectory.times - self.trajectory.times[0]

    def training(self) -> JointTrajectory:
        """The part the learner sees."""
        tr, n = self.trajectory, self.n_train
        return JointTrajectory(tr.times[:n].copy(), tr.angles[:n].copy(), tr.joints, tr.valid[:n].copy(),
                               tr.repaired[:n].copy(), source=f"{tr.source} (first {n} frames)")


def split_clip(trajectory: JointTrajectory, train_fraction: float = 0.5, window_end: float = 0.8) -> Split:
    """Cut a clip for the protocol: train on the first ``train_fraction``, score up to ``window_end``.

    Raises
    ------
    ValueError
        Fractions out of order, or a clip too short for a window of 2 frames.
    """
    if not 0.0 < train_fraction < window_end <= 1.0:
        raise ValueError(f"need 0 < train_fraction < window_end <= 1, got {train_fraction}, {window_end}")
    n = trajectory.n_frames
    n_train = int(round(train_fraction * n))
    n_end = int(round(window_end * n))
    if n_train < 4 or n_end - n_train < 2:
        raise ValueError(f"{trajectory.source or 'clip'}: {n} frames are too few for the protocol")
    scored = []
    for k in range(len(trajectory.joints)):
        ok = trajectory.valid[:, k] & np.isfinite(trajectory.angles[:, k])
        if ok.sum() >= 2 and np.ptp(trajectory.angles[ok, k]) >= MIN_RANGE_DEG:
            scored.append(k)
    return Split(trajectory, n_train, slice(n_train, n_end), scored)


def dominant_frequency(values: np.ndarray, fs: float, band_hz: tuple[float, float] = DOMINANT_BAND_HZ,
                       pad_to: int = 4096) -> float:
    """Strongest frequency (Hz) of a signal in ``band_hz``: Hann window, zero-padded FFT, mean removed.

    Parameters
    ----------
    values : ndarray, shape (n,)
    fs : float
        Sample rate (Hz).

    Returns
    -------
    float
        NaN when the band holds no FFT bin or the signal is constant.
    """
    x = np.asarray(values, dtype=np.float64)
    x = (x - x.mean()) * np.hanning(x.size)
    n = max(pad_to, 8 * (1 << int(np.ceil(np.log2(max(x.size, 2))))))
    power = np.abs(np.fft.rfft(x, n)) ** 2
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    band = (freqs >= band_hz[0]) & (freqs <= band_hz[1])
    if not band.any() or not np.any(power[band] > 0):
        return float("nan")
    return float(freqs[band][int(np.argmax(power[band]))])


@dataclass
class JointContinuation:
    """The continuation figures of one scored joint (NaN where a figure does not apply)."""

    joint: str
    nrmse: float
    aligned_nrmse: float
    offset_error: float
    range_deg: float
    moving: bool
    amplitude_ratio: float = float("nan")
    frequency_ratio: float = float("nan")
    rhythm_kept: bool = False
    rhythm_share: float = float("nan")
    params: float = float("nan")
    samples: int = 0
    extra: dict = field(default_factory=dict)


def score_prediction(split: Split, prediction: np.ndarray, fine_times: np.ndarray | None = None,
                     fine_prediction: np.ndarray | None = None) -> list[JointContinuation]:
    """Score a prediction of the whole clip on the window.

    Parameters
    ----------
    split : Split
    prediction : ndarray, shape (n, J)
        Predicted angles at every frame of the clip (degrees), columns in the
        trajectory's joint order; NaN columns count as missing (NRMSE inf).
    fine_times, fine_prediction : ndarray, shapes (m,), (m, J), optional
        The prediction on a longer grid (same frame step, starting at 0) for the
        phase alignment's shifts past the clip's end; default ``prediction``.

    Returns
    -------
    list of JointContinuation
        One per scored joint.
    """
    tr = split.trajectory
    times = split.times
    fs = 1.0 / float(np.median(np.diff(times)))
    if fine_times is None:
        fine_times, fine_prediction = times, prediction
    w = split.window
    out = []
    for k in split.scored:
        name = tr.joints[k]
        ok_all = tr.valid[:, k] & np.isfinite(tr.angles[:, k])
        rng = float(np.ptp(tr.angles[ok_all, k]))
        demo = tr.angles[w, k]
        ok = ok_all[w]
        pred = prediction[w, k]
        if not ok.any() or not np.all(np.isfinite(pred[ok])):
            # A lost prediction scores as the worst: whether the joint moves is the demonstration's
            # to say (said by the prediction, a lost joint left the rhythm-kept count, which rose)
            moving = bool(ok.any() and np.std(demo[ok]) >= MOVING_STD_DEG)
            out.append(JointContinuation(name, float("inf"), float("inf"), float("inf"), rng, moving))
            continue
        d, p = demo[ok], pred[ok]
        nrmse = 100.0 * float(np.sqrt(np.mean((p - d) ** 2))) / rng
        filled = np.interp(times[w], times[w][ok], d) if not ok.all() else demo
        f_demo = dominant_frequency(filled, fs)
        aligned = _aligned_nrmse(times[w][ok], d, fine_times, fine_prediction[:, k], f_demo, rng, fs)
        offset = 100.0 * abs(float(p.mean() - d.mean())) / rng
        moving = bool(np.std(d) >= MOVING_STD_DEG)
        jc = JointContinuation(name, nrmse, min(aligned, nrmse), offset, rng, moving)
        if moving:
            jc.amplitude_ratio = float(np.std(p) / np.std(d))
            f_pred = dominant_frequency(pred, fs)
            jc.frequency_ratio = float(f_pred / f_demo) if np.isfinite(f_pred) and f_demo > 0 else float("nan")
            jc.rhythm_kept = bool(AMPLITUDE_KEPT[0] <= jc.amplitude_ratio <= AMPLITUDE_KEPT[1]
                                  and abs(jc.frequency_ratio - 1.0) <= FREQUENCY_KEPT)
        out.append(jc)
    return out


def _aligned_nrmse(t_win: np.ndarray, demo: np.ndarray, fine_t: np.ndarray, fine_pred: np.ndarray,
                   f_demo: float, rng: float, fs: float) -> float:
    """Smallest NRMSE% over shifts of the prediction by up to half the demo's period (frame steps)."""
    if not np.isfinite(f_demo) or f_demo <= 0:
        return float("inf")
    max_shift = 0.5 / f_demo
    n_shift = int(np.floor(max_shift * fs + 1e-9))
    best = float("inf")
    for s in range(-n_shift, n_shift + 1):
        shifted = np.interp(t_win + s / fs, fine_t, fine_pred, left=np.nan, right=np.nan)
        if not np.all(np.isfinite(shifted)):
            continue
        best = min(best, 100.0 * float(np.sqrt(np.mean((shifted - demo) ** 2))) / rng)
    return best


def fine_grid(split: Split, margin_s: float = 2.0) -> np.ndarray:
    """The clip's frame grid from 0, extended by ``margin_s`` past its end (for the phase shifts), shape (m,)."""
    times = split.times
    step = float(np.median(np.diff(times)))
    extra = np.arange(1, int(np.ceil(margin_s / step)) + 1) * step + times[-1]
    return np.concatenate([times, extra])


# --- the baselines of metrics.md -------------------------------------------------------------------


def _train_part(split: Split, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Times and values of joint column ``k`` in the training part, gaps filled linearly, shapes (n_train,)."""
    tr, n = split.trajectory, split.n_train
    t = split.times[:n]
    ok = tr.valid[:n, k] & np.isfinite(tr.angles[:n, k])
    if ok.sum() < 2:
        return t, np.full(n, np.nan)
    return t, np.interp(t, t[ok], tr.angles[:n, k][ok])


def predict_hold(split: Split, times: np.ndarray) -> np.ndarray:
    """Hold baseline: the last (valid) training sample of each joint, held; shape (len(times), J)."""
    tr, n = split.trajectory, split.n_train
    out = np.full((len(times), len(tr.joints)), np.nan)
    for k in range(len(tr.joints)):
        ok = np.flatnonzero(tr.valid[:n, k] & np.isfinite(tr.angles[:n, k]))
        if ok.size:
            out[:, k] = tr.angles[ok[-1], k]
    return out


def autocorrelation_period(values: np.ndarray, fs: float, band_hz: tuple[float, float] = BASELINE_BAND_HZ) -> float:
    """Period (s) at the highest autocorrelation peak among lags of 1/f for f in ``band_hz``; NaN if none."""
    x = np.asarray(values, dtype=np.float64) - np.mean(values)
    n = x.size
    lo = max(1, int(np.floor(fs / band_hz[1])))
    hi = min(n - 2, int(np.ceil(fs / band_hz[0])))
    if hi <= lo or not np.any(x):
        return float("nan")
    spec = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(spec * np.conj(spec))[:n]
    ac = ac / np.maximum(n - np.arange(n), 1)  # unbiased: long lags are not penalised for having fewer terms
    ac /= ac[0]
    lags = np.arange(lo, hi + 1)
    peaks = [lag for lag in lags if ac[lag] >= ac[lag - 1] and ac[lag] >= ac[min(lag + 1, n - 1)]]
    if not peaks:
        return float("nan")
    best = max(peaks, key=lambda lag: ac[lag])
    if 0 < best < n - 1:  # parabolic refinement of the peak between samples
        y0, y1, y2 = ac[best - 1], ac[best], ac[best + 1]
        den = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        return float((best + np.clip(frac, -0.5, 0.5)) / fs)
    return float(best / fs)


def predict_repeat(split: Split, times: np.ndarray) -> np.ndarray:
    """Repeat baseline: the last period of the training part (autocorrelation, 0.4-4 Hz), repeated."""
    tr, n = split.trajectory, split.n_train
    out = predict_hold(split, times)
    t_end = split.times[n - 1]
    for k in range(len(tr.joints)):
        t, v = _train_part(split, k)
        if not np.all(np.isfinite(v)):
            continue
        fs = 1.0 / float(np.median(np.diff(t)))
        period = autocorrelation_period(v, fs)
        if not np.isfinite(period) or period > t_end:
            continue
        future = times > t_end
        # the sample at t maps back into the last period (t_end - period, t_end]
        back = t_end - period + np.mod(times[future] - t_end, period)
        out[future, k] = np.interp(back, t, v)
        out[~future, k] = np.interp(times[~future], t, v)
    return out


def predict_fourier(split: Split, times: np.ndarray, n_harmonics: int = FOURIER_HARMONICS,
                    fit_share: float = FOURIER_FIT_SHARE) -> np.ndarray:
    """Fourier baseline: one shared frequency for every scored joint, offset + harmonics per joint.

    The frequency is the least-squares best on a grid over 0.4-4 Hz (sum of the
    joints' range-normalised squared errors), the fit uses the last
    ``fit_share`` of the training part; joints not scored hold their last value.
    """
    tr, n = split.trajectory, split.n_train
    out = predict_hold(split, times)
    cols = [k for k in split.scored]
    if not cols:
        return out
    first = n - max(int(round(fit_share * n)), 2 * n_harmonics + 2)
    first = max(first, 0)
    t = split.times[first:n]
    ys, ws = [], []
    for k in cols:
        _, v = _train_part(split, k)
        ys.append(v[first:])
        ok_all = tr.valid[:, k] & np.isfinite(tr.angles[:, k])
        ws.append(1.0 / max(float(np.ptp(tr.angles[ok_all, k])), 1e-9))
    y = np.column_stack(ys) * np.asarray(ws)[None, :]
    finite = np.all(np.isfinite(y), axis=0)
    grid = np.geomspace(BASELINE_BAND_HZ[0], BASELINE_BAND_HZ[1], 600)
    best_f, best_sse = grid[0], np.inf
    for f in grid:
        a = _fourier_design(t, f, n_harmonics)
        coef, *_ = np.linalg.lstsq(a, y[:, finite], rcond=None)
        sse = float(np.sum((y[:, finite] - a @ coef) ** 2))
        if sse < best_sse:
            best_f, best_sse = f, sse
    a = _fourier_design(t, best_f, n_harmonics)
    for c, k in enumerate(cols):
        if not finite[c]:
            continue
        coef, *_ = np.linalg.lstsq(a, ys[c], rcond=None)
        out[:, k] = _fourier_design(times, best_f, n_harmonics) @ coef
    return out


def _fourier_design(t: np.ndarray, f: float, n_harmonics: int) -> np.ndarray:
    h = np.arange(1, n_harmonics + 1)
    arg = 2 * np.pi * f * t[:, None] * h[None, :]
    return np.column_stack([np.ones_like(t), np.cos(arg), np.sin(arg)])


#: Numbers each baseline holds per joint (metrics.md): hold 1, Fourier 1 + 2 H (+ the shared frequency
#: makes 8 with three harmonics); repeat holds a whole period of samples (not a model: reported as NaN).
BASELINE_PARAMS = {"hold": 1.0, "repeat": float("nan"), "fourier": 2.0 + 2 * FOURIER_HARMONICS}
BASELINES = {"hold": predict_hold, "repeat": predict_repeat, "fourier": predict_fourier}
