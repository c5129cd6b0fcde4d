"""Per-segment reductions over stacked clips (clip after clip in one array), without Python loops."""

from __future__ import annotations

import warnings

import numpy as np


def segment_medians(values: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Median of each column within each segment, ignoring NaN, without a Python loop over segments.

    Parameters
    ----------
    values : ndarray, shape (n, k)
    bounds : ndarray of int, shape (n_segments + 1,)
        Offsets; segments may not be empty.

    Returns
    -------
    ndarray, shape (n_segments, k)
        NaN for a column with no finite value in a segment.
    """
    bounds = np.asarray(bounds)
    starts = bounds[:-1]
    n = values.shape[0]
    if len(starts) == 1:
        with np.errstate(invalid="ignore"):
            if np.isfinite(values).all():
                return np.median(values, axis=0, keepdims=True)
            if not np.isfinite(values).any():
                return np.full((1, values.shape[1]), np.nan)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns give NaN, as documented
                return np.nanmedian(values, axis=0, keepdims=True)
    finite = np.isfinite(values)
    # One sort for every column: segment number as the major key, the value as
    # the minor one (shifted to [1, 3M]); NaN sorts after its segment's values.
    span = float(np.abs(values[finite]).max()) + 1.0 if finite.any() else 1.0
    seg = np.repeat(np.arange(len(starts), dtype=np.float64), np.diff(bounds))[:, None]
    key = seg * (8.0 * span) + np.where(finite, values + 2.0 * span, 6.0 * span)
    ordered = np.sort(key, axis=0) - seg * (8.0 * span) - 2.0 * span
    count = np.add.reduceat(finite.astype(np.int64), starts, axis=0)
    lo = starts[:, None] + np.maximum(count - 1, 0) // 2
    hi = np.minimum(starts[:, None] + np.maximum(count, 1) // 2, n - 1)
    med = 0.5 * (np.take_along_axis(ordered, lo, axis=0) + np.take_along_axis(ordered, hi, axis=0))
    med[count == 0] = np.nan
    return med
