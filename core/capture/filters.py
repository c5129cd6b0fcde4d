"""Smoothing: zero-phase Butterworth for recorded clips, One Euro for the live path.

Recorded clips are filtered forwards and backwards (no lag). The default
cutoff, 4 Hz, keeps a 1-2 Hz wave and its first harmonics at full amplitude
while removing the frame-to-frame jitter of a Kinect-class tracker; at 15 fps
(Nyquist 7.5 Hz) it still leaves a clear stop band.

The live path cannot look ahead, so it uses the One Euro filter (Casiez,
Roussel and Vogel, CHI 2012): an exponential smoother whose cutoff rises with
the signal's speed, so it smooths hard at rest and lags little in fast moves.
"""

from __future__ import annotations

import math

import numpy as np

from core.capture.cleanup import gap_runs

#: Default cutoff of the zero-phase smoother (Hz).
DEFAULT_CUTOFF_HZ = 4.0
#: Shortest valid run (samples) that is smoothed; shorter runs are left as they are.
MIN_SMOOTH_RUN = 4

_SOS_CACHE: dict[tuple[float, int], np.ndarray] = {}


def _sos(normalised_cutoff: float, order: int) -> np.ndarray:
    key = (round(normalised_cutoff, 6), order)
    sos = _SOS_CACHE.get(key)
    if sos is None:
        from scipy.signal import butter  # scipy.signal takes a second to import: only when smoothing

        sos = butter(order, key[0], output="sos")
        _SOS_CACHE[key] = sos
    return sos


def zero_phase_smooth(times: np.ndarray, values: np.ndarray, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                      order: int = 2) -> np.ndarray:
    """Butterworth low-pass run forwards and backwards over each valid run.

    Parameters
    ----------
    times : ndarray, shape (n_frames,)
        Seconds; the sample rate is taken from the median step.
    values : ndarray, shape (n_frames, n_cols)
        NaN marks invalid samples; each contiguous valid run is filtered on its
        own, so gaps never leak into the data.
    cutoff_hz : float
        -3 dB point of each pass (a little lower overall, since it runs twice).
    order : int

    Returns
    -------
    ndarray, shape (n_frames, n_cols)
        NaN where the input is NaN.
    """
    values = np.asarray(values, dtype=np.float64)
    n = values.shape[0]
    if n < MIN_SMOOTH_RUN:
        return values.copy()
    fs = 1.0 / float(np.median(np.diff(times)))
    wn = cutoff_hz / (0.5 * fs)
    if wn >= 1.0:
        return values.copy()  # the cutoff is above Nyquist: nothing to remove
    sos = _sos(wn, order)
    out = values.copy()
    finite = np.isfinite(values)
    full = finite.all(axis=0)
    if full.any():
        out[:, full] = _filt(sos, values[:, full])
    for c in np.flatnonzero(~full):
        for start, stop in gap_runs(finite[:, c]):
            if stop - start >= MIN_SMOOTH_RUN:
                out[start:stop, c] = _filt(sos, values[start:stop, c])
    return out


def smooth_series_inplace(values: np.ndarray, starts: np.ndarray, lengths: np.ndarray, cols: np.ndarray,
                          wn: np.ndarray, order: int = 2) -> None:
    """Zero-phase smoothing of many series held in one array, in a few filter calls.

    Each series ``k`` is ``values[starts[k]:starts[k] + lengths[k], cols[k]]``
    (all finite, at least :data:`MIN_SMOOTH_RUN` long) with normalised cutoff
    ``wn[k]``. Series with the same cutoff and similar length are gathered into
    the columns of one matrix (odd-extended exactly as ``scipy.signal.sosfiltfilt``
    does, then held), run forwards, gathered reversed, run again, and scattered
    back: the result equals :func:`zero_phase_smooth` series by series, while a
    folder of short clips costs a handful of filter calls instead of thousands.

    Parameters
    ----------
    values : ndarray, shape (n_frames, n_cols)
        Modified in place.
    starts, lengths, cols : ndarray of int, shape (n_series,)
    wn : ndarray, shape (n_series,)
        Cutoff over Nyquist, in (0, 1).
    order : int
    """
    if len(starts) == 0:
        return
    pad_full = 3 * (2 * ((order + 1) // 2) + 1)
    pads = np.minimum(pad_full, lengths - 1)
    ext_len = lengths + 2 * pads
    bucket = np.ceil(np.log2(ext_len)).astype(np.int64)
    keys = np.round(wn, 6)
    for key in np.unique(np.stack([keys, bucket], axis=1), axis=0):
        sel = np.flatnonzero((keys == key[0]) & (bucket == key[1]))
        _smooth_bucket(values, starts[sel], lengths[sel], cols[sel], pads[sel], ext_len[sel],
                       _sos(float(key[0]), order))


def _smooth_bucket(values, starts, lengths, cols, pads, ext_len, sos) -> None:
    n_max = int(ext_len.max())
    r = np.arange(n_max)[:, None]
    # Odd extension: x[-j] reflected through x[0] on the left, through x[n-1] on the right.
    j = np.minimum(r, ext_len - 1) - pads
    left = j < 0
    right = j > lengths - 1
    src = np.where(left, -j, np.where(right, 2 * (lengths - 1) - j, j))
    x = values[starts + src, cols]
    x0 = values[starts, cols]
    xn = values[starts + lengths - 1, cols]
    ext = np.where(left, 2 * x0 - x, np.where(right, 2 * xn - x, x))
    from scipy.signal import sosfilt

    zi = _sos_zi(sos)[:, :, None]
    fwd, _ = sosfilt(sos, ext, axis=0, zi=zi * ext[0])
    rev = np.take_along_axis(fwd, np.maximum(ext_len - 1 - r, 0), axis=0)
    back, _ = sosfilt(sos, rev, axis=0, zi=zi * rev[0])
    k, s = np.nonzero(np.arange(int(lengths.max()))[:, None] < lengths)
    values[starts[s] + k, cols[s]] = back[ext_len[s] - 1 - pads[s] - k, s]


_ZI_CACHE: dict[bytes, np.ndarray] = {}


def _sos_zi(sos: np.ndarray) -> np.ndarray:
    key = sos.tobytes()
    zi = _ZI_CACHE.get(key)
    if zi is None:
        from scipy.signal import sosfilt_zi

        zi = sosfilt_zi(sos)
        _ZI_CACHE[key] = zi
    return zi


def _filt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    from scipy.signal import sosfiltfilt

    # Odd padding keeps the run's ends in place; short runs get a shorter pad.
    padlen = min(3 * (2 * len(sos) + 1), x.shape[0] - 1)
    return sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)


class OneEuroFilter:
    """Causal speed-adaptive low-pass filter for one scalar signal.

    Parameters
    ----------
    min_cutoff : float
        Cutoff (Hz) at rest: lower means less jitter, more lag when slow.
    beta : float
        Cutoff increase per unit of speed (Hz per signal unit per second):
        higher means less lag in fast moves.
    d_cutoff : float
        Cutoff (Hz) of the speed estimate.

    Notes
    -----
    ``__call__(t, x)`` takes the sample time in seconds and returns the
    filtered value. A NaN input returns NaN and leaves the state untouched;
    :meth:`reset` forgets the state (e.g. after a long gap).
    """

    __slots__ = ("min_cutoff", "beta", "d_cutoff", "_t", "_x", "_dx")

    def __init__(self, min_cutoff: float = 1.0, beta: float = 0.01, d_cutoff: float = 1.0):
        if min_cutoff <= 0 or d_cutoff <= 0 or beta < 0:
            raise ValueError("OneEuroFilter needs min_cutoff > 0, d_cutoff > 0 and beta >= 0")
        self.min_cutoff = float(min_cutoff)
        self.beta = float(beta)
        self.d_cutoff = float(d_cutoff)
        self._t: float | None = None
        self._x = 0.0
        self._dx = 0.0

    def reset(self) -> None:
        """Forget the previous samples."""
        self._t = None
        self._dx = 0.0

    @property
    def value(self) -> float:
        """Last filtered value (NaN before the first sample)."""
        return self._x if self._t is not None else math.nan

    def __call__(self, t: float, x: float) -> float:
        if x != x:  # NaN: nothing to learn from
            return math.nan
        t_prev = self._t
        if t_prev is None or t <= t_prev:
            if t_prev is None:
                self._t, self._x, self._dx = t, x, 0.0
                return x
            return self._x  # a repeated or out-of-order time stamp changes nothing
        dt = t - t_prev
        two_pi_dt = 2.0 * math.pi * dt
        # alpha = 1 / (1 + tau / dt) with tau = 1 / (2 pi fc)
        a_d = two_pi_dt * self.d_cutoff / (1.0 + two_pi_dt * self.d_cutoff)
        dx = self._dx + a_d * ((x - self._x) / dt - self._dx)
        cutoff = self.min_cutoff + self.beta * abs(dx)
        a = two_pi_dt * cutoff / (1.0 + two_pi_dt * cutoff)
        self._x += a * (x - self._x)
        self._dx = dx
        self._t = t
        return self._x
