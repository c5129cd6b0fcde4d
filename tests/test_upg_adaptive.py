"""Adaptive-frequency oscillator pool and the fast adaptive Fourier series."""

from __future__ import annotations

import numpy as np
import pytest

from core.upg import adaptive
from core.upg.adaptive import AdaptiveOscillatorPool
from core.upg.afs import AdaptiveFourierSeries

TWO_PI = 2 * np.pi


def three_harmonics(t, w=10.0):
    amps, phases = np.array([1.0, 0.6, 0.4]), np.array([0.3, -1.0, 2.0])
    k = np.arange(1, 4)
    return (amps[:, None] * np.cos(np.outer(k * w, t) + phases[:, None])).sum(axis=0), amps, phases


def test_pool_learns_a_three_harmonic_signal_to_one_percent():
    """Classic constants (g 8, mu 1, eps 0.9, eta 0.5, tau 2), initial guesses 0.8, 1.8, 3.3 x w.

    After 2,070 cycles of the fundamental (the doc's ~2,000): frequencies and
    amplitudes within 1% (relative), phases relative to the fundamental within
    1% of a cycle (0.063 rad), and the residual over the last 5 cycles below 1%
    of the signal's RMS.
    """
    pytest.importorskip("numba", reason="the 1.3 M-step run needs the compiled kernel (pip install numba)")
    w, dt = 10.0, 0.001
    t = np.arange(0, 1300.0, dt)
    signal, amps, phases = three_harmonics(t, w)
    pool = AdaptiveOscillatorPool([0.8 * w, 1.8 * w, 3.3 * w])
    output = pool.learn(signal, dt)
    freqs, learned_amps, rel = pool.components(dt)
    np.testing.assert_allclose(freqs, w * np.arange(1, 4), rtol=0.01)
    np.testing.assert_allclose(learned_amps, amps, rtol=0.01)
    expected_rel = phases - np.arange(1, 4) * phases[0]
    assert np.abs((rel - expected_rel + np.pi) % TWO_PI - np.pi).max() < 0.01 * TWO_PI
    last = slice(-int(5 * TWO_PI / w / dt), None)
    assert np.sqrt(np.mean((signal[last] - output[last]) ** 2)) < 0.01 * np.sqrt(np.mean(signal ** 2))
    # run on its own, the pool replays the signal (phases stay locked)
    replay = pool.replay(int(3 * TWO_PI / w / dt), dt)
    t_next = t[-1] + dt * np.arange(1, replay.size + 1)
    assert np.sqrt(np.mean((replay - three_harmonics(t_next, w)[0]) ** 2)) < 0.02 * np.sqrt(np.mean(signal ** 2))


def test_compiled_kernel_equals_the_python_fallback():
    """The numba kernel and the plain-Python function it compiles integrate identically."""
    dt = 0.001
    signal = three_harmonics(np.arange(0, 2.0, dt))[0]
    states = []
    for kernel in (adaptive._pool_kernel, adaptive._pool_kernel_fast):
        pool = AdaptiveOscillatorPool([8.0, 18.0, 33.0])
        out = np.empty(signal.size)
        kernel(signal, dt, pool.x, pool.y, pool.w, pool.alpha, pool.phi, 8.0, 1.0, 0.9, 0.5, 2.0, out)
        states.append(np.concatenate([out, pool.x, pool.w, pool.alpha, pool.phi]))
    np.testing.assert_allclose(states[0], states[1], rtol=1e-9, atol=1e-12)


WAVEFORMS = {
    "two harmonics + offset": lambda x: np.sin(x) + 0.5 * np.sin(2 * x + 1) + 0.2,
    "triangle": lambda x: 2 / np.pi * np.arcsin(np.sin(x + 2)),
    "rounded square": lambda x: np.tanh(3 * np.sin(x)),
}


@pytest.mark.parametrize("shape", sorted(WAVEFORMS))
@pytest.mark.parametrize("guess", [0.75, 1.25])
@pytest.mark.parametrize("rate", [30, 100])
def test_fourier_series_finds_the_frequency_within_five_cycles(shape, guess, rate):
    """K 20, eta 2, M 10; initial guess 25% off; 1 Hz clean signal sampled at 30 or 100 Hz.

    Tolerance: the cycle-averaged frequency is within 2% at the end of the 5th
    cycle (the raw W still ripples while the series learns the waveform), and
    the raw W within 2% over cycles 20-25.
    """
    w = TWO_PI
    t = np.arange(1, 25 * rate + 1) / rate
    afs = AdaptiveFourierSeries(guess * w)
    _, raw, per_cycle = afs.run(WAVEFORMS[shape](w * t), 1.0 / rate)
    assert abs(per_cycle[5 * rate - 1] / w - 1) < 0.02
    assert np.abs(raw[20 * rate:] / w - 1).max() < 0.02
    assert afs.frequency == raw[-1] and afs.cycle_frequency == per_cycle[-1]


def test_fourier_series_learns_the_waveform_and_works_in_degrees_with_a_scale():
    w, rate = TWO_PI * 0.9, 30
    t = np.arange(1, 30 * rate + 1) / rate
    unit = WAVEFORMS["two harmonics + offset"](w * t)
    est_unit, raw_unit, _ = AdaptiveFourierSeries(w * 1.2).run(unit, 1 / rate)
    # the same signal as a joint angle: 40 deg offset, 25 deg per unit
    est_deg, raw_deg, _ = AdaptiveFourierSeries(w * 1.2, scale=25.0).run(40.0 + 25.0 * unit, 1 / rate)
    np.testing.assert_allclose(raw_deg, raw_unit, rtol=1e-9)
    np.testing.assert_allclose(est_deg, 40.0 + 25.0 * est_unit, rtol=1e-9, atol=1e-7)
    assert np.abs(est_unit - unit)[-3 * rate:].max() < 0.05  # of a peak-to-peak of ~2.6


@pytest.mark.parametrize("kwargs, message", [
    (dict(frequency=0.0), "frequency"), (dict(frequency=1.0, K=-1.0), "K"), (dict(frequency=1.0, n_harmonics=0), "n_harmonics"),
])
def test_fourier_series_rejects_bad_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AdaptiveFourierSeries(**kwargs)


def test_pool_rejects_bad_parameters():
    with pytest.raises(ValueError, match="frequencies"):
        AdaptiveOscillatorPool([1.0, -2.0])
    with pytest.raises(ValueError, match="mu"):
        AdaptiveOscillatorPool([1.0], mu=0.0)
    with pytest.raises(ValueError, match="dt"):
        AdaptiveOscillatorPool([1.0]).learn(np.zeros(3), 0.0)
