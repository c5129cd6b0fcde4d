"""Smoothing: zero-phase Butterworth for clips, One Euro for the live path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.capture.filters import OneEuroFilter, smooth_series_inplace, zero_phase_smooth


def _run(filt: OneEuroFilter, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.array([filt(float(a), float(b)) for a, b in zip(t, x)])


def _time_lag(speed: float, beta: float) -> float:
    """Steady-state lag (seconds) of the filter behind a ramp of ``speed`` units/s."""
    t = np.arange(300) / 30.0
    y = _run(OneEuroFilter(min_cutoff=1.0, beta=beta, d_cutoff=1.0), t, speed * t)
    return float((speed * t[-1] - y[-1]) / speed)


def test_one_euro_lag_falls_with_speed() -> None:
    slow, fast = _time_lag(10.0, 0.05), _time_lag(300.0, 0.05)
    assert fast < 0.3 * slow
    # With beta = 0 it is a plain exponential smoother: the lag in time does not depend on speed.
    assert _time_lag(10.0, 0.0) == pytest.approx(_time_lag(300.0, 0.0), rel=1e-6)


def test_one_euro_reduces_jitter_at_rest() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(600) / 30.0
    x = 45.0 + rng.normal(scale=1.5, size=t.size)
    y = _run(OneEuroFilter(min_cutoff=1.0, beta=0.02), t, x)
    assert np.std(y[60:]) < 0.35 * np.std(x[60:])
    assert np.mean(y[60:]) == pytest.approx(45.0, abs=0.3)


def test_one_euro_is_causal_and_handles_nan_and_reset() -> None:
    f = OneEuroFilter()
    assert math.isnan(f.value)
    assert f(0.0, 10.0) == 10.0  # the first sample passes through
    v = f(1 / 30, 20.0)
    assert 10.0 < v < 20.0
    assert math.isnan(f(2 / 30, math.nan)) and f.value == v  # NaN changes nothing
    assert f(2 / 30, 50.0) != v
    f.reset()
    assert f(3 / 30, -5.0) == -5.0
    with pytest.raises(ValueError):
        OneEuroFilter(min_cutoff=0.0)


def test_zero_phase_keeps_a_wave_in_place_and_removes_noise() -> None:
    rng = np.random.default_rng(1)
    fs = 15.0
    t = np.arange(90) / fs
    wave = 40.0 * np.sin(2 * np.pi * 1.0 * t)
    noisy = wave + rng.normal(scale=3.0, size=t.size)
    out = zero_phase_smooth(t, noisy[:, None])[:, 0]
    inner = slice(10, -10)
    assert np.sqrt(np.mean((out[inner] - wave[inner]) ** 2)) < 0.6 * 3.0
    # No lag: the cross-correlation with the true wave peaks at zero shift.
    shifts = range(-3, 4)
    corr = [np.dot(np.roll(out, s)[inner], wave[inner]) for s in shifts]
    assert list(shifts)[int(np.argmax(corr))] == 0
    # The 1 Hz amplitude survives (within 5 %).
    clean = zero_phase_smooth(t, wave[:, None])[:, 0]
    assert np.ptp(clean[inner]) == pytest.approx(np.ptp(wave[inner]), rel=0.05)


def test_zero_phase_filters_each_valid_run_separately() -> None:
    t = np.arange(40) / 30.0
    v = np.sin(t)[:, None].repeat(2, axis=1)
    v[15:20, 1] = np.nan
    v[38, 1] = np.nan  # leaves a 1-sample run at the end: too short to filter, kept as is
    out = zero_phase_smooth(t, v)
    assert np.isnan(out[15:20, 1]).all() and np.isnan(out[38, 1])
    assert out[39, 1] == v[39, 1]
    np.testing.assert_allclose(out[:15, 1], zero_phase_smooth(t[:15], v[:15, 1:])[:, 0])


def test_batched_series_smoothing_equals_one_by_one() -> None:
    rng = np.random.default_rng(2)
    values = rng.normal(size=(300, 4)).cumsum(axis=0)
    starts = np.array([0, 10, 50, 4, 100, 60])
    lengths = np.array([10, 40, 4, 200, 150, 240])
    cols = np.array([0, 0, 1, 2, 3, 1])
    wn = np.array([0.5, 0.5, 0.5, 0.3, 0.5, 0.5])
    out = values.copy()
    smooth_series_inplace(out, starts, lengths, cols, wn)
    for a, n, c, w in zip(starts, lengths, cols, wn):
        t = np.arange(n) / 30.0
        ref = zero_phase_smooth(t, values[a:a + n, c:c + 1], cutoff_hz=w * 15.0)[:, 0]
        np.testing.assert_allclose(out[a:a + n, c], ref, atol=1e-9)
    untouched = np.ones(values.shape, bool)
    for a, n, c in zip(starts, lengths, cols):
        untouched[a:a + n, c] = False
    np.testing.assert_array_equal(out[untouched], values[untouched])
