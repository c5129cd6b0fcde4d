"""Fast on-line frequency learning: one adaptive phase oscillator plus an adaptive Fourier series.

Petric, Gams, Ijspeert, Zlajpah (2011)::

    phi' = W - K e sin(phi)
    W'   = -K e sin(phi)
    yhat = sum_{c=0..M} ( alpha_c cos(c phi) + beta_c sin(c phi) )
    alpha_c' = eta e cos(c phi),  beta_c' = eta e sin(c phi),  e = y - yhat

The oscillator's frequency ``W`` locks onto the fundamental of the input within
a few cycles, and the series learns the waveform at the same time. The update
is not scale-free: ``e`` enters the phase law directly, so signals in degrees
(tens of degrees) are divided by ``scale`` first (the series then works in
those units; the returned estimate is scaled back). As the design notes warn,
joint angles carry large offsets: the constant term ``alpha_0`` starts at the
first sample (or at ``offset``), otherwise the frequency collapses towards 0.

Samples arrive at the caller's rate; between two samples the input is
interpolated linearly and the equations are Euler-integrated in sub-steps of at
most ``max_step`` seconds (``K e dt`` must stay well below 1).
"""

from __future__ import annotations

import math

import numpy as np


class AdaptiveFourierSeries:
    """On-line frequency and waveform estimator for one periodic signal.

    Parameters
    ----------
    frequency : float
        Initial angular frequency guess (rad/s), > 0.
    n_harmonics : int
        M, the number of harmonics of the series (10 in the paper).
    K : float
        Phase/frequency coupling gain (20).
    eta : float
        Fourier learning rate (2).
    scale : float
        Signal units per model unit (e.g. the expected amplitude in degrees).
    offset : float, optional
        Initial constant term (signal units); default the first sample.
    max_step : float
        Largest Euler sub-step (s).
    """

    def __init__(self, frequency: float, n_harmonics: int = 10, K: float = 20.0, eta: float = 2.0,
                 scale: float = 1.0, offset: float | None = None, max_step: float = 0.002) -> None:
        if not (math.isfinite(frequency) and frequency > 0):
            raise ValueError(f"frequency must be positive, got {frequency!r}")
        if int(n_harmonics) < 1:
            raise ValueError(f"n_harmonics must be >= 1, got {n_harmonics!r}")
        for name, value in (("K", K), ("eta", eta), ("scale", scale), ("max_step", max_step)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value!r}")
        self.K, self.eta, self.scale, self.max_step = float(K), float(eta), float(scale), float(max_step)
        self._harmonic = np.arange(int(n_harmonics) + 1, dtype=np.float64)
        self._alpha = np.zeros(self._harmonic.size)
        self._beta = np.zeros(self._harmonic.size)
        self._offset = offset
        self._omega = float(frequency)
        self._phi = 0.0
        self._last: float | None = None
        # integral of W and time since the oscillator's phase last crossed a multiple of 2 pi
        self._cycle_integral = 0.0
        self._cycle_time = 0.0
        self._cycle_frequency = float(frequency)

    @property
    def frequency(self) -> float:
        """Current angular frequency estimate (rad/s)."""
        return self._omega

    @property
    def cycle_frequency(self) -> float:
        """``W`` averaged over the oscillator's last complete cycle (rad/s): the ripple of the
        raw estimate (``W' = -K e sin(phi)`` while the series is still learning) averages out."""
        return self._cycle_frequency

    @property
    def phase(self) -> float:
        """Oscillator phase (rad, in [0, 2 pi))."""
        return self._phi % (2 * math.pi)

    def estimate(self) -> float:
        """The series' value at the current phase (signal units)."""
        c = self._harmonic * self._phi
        return float(self.scale * (self._alpha @ np.cos(c) + self._beta @ np.sin(c)))

    def step(self, y: float, dt: float) -> float:
        """Feed the sample ``y`` taken ``dt`` seconds after the previous one; returns the estimate yhat.

        The first call only initialises (the constant term, unless ``offset`` was
        given) and returns the estimate at phase 0.
        """
        y = float(y) / self.scale
        if self._last is None:
            self._alpha[0] = y if self._offset is None else float(self._offset) / self.scale
            self._last = y
            return self.estimate()
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        n_sub = max(1, math.ceil(dt / self.max_step))
        h = dt / n_sub
        y_prev, harmonic, alpha, beta = self._last, self._harmonic, self._alpha, self._beta
        K, eta = self.K, self.eta
        phi, omega = self._phi, self._omega
        cycle_integral, cycle_time = self._cycle_integral, self._cycle_time
        for k in range(1, n_sub + 1):
            y_k = y_prev + (y - y_prev) * (k / n_sub)
            angle = harmonic * phi
            cos_c, sin_c = np.cos(angle), np.sin(angle)
            err = y_k - (alpha @ cos_c + beta @ sin_c)
            pull = K * err * math.sin(phi)
            alpha += (h * eta * err) * cos_c
            beta += (h * eta * err) * sin_c
            cycle_integral += h * omega
            cycle_time += h
            turns = math.floor(phi / (2 * math.pi))
            phi += h * (omega - pull)
            omega -= h * pull
            if math.floor(phi / (2 * math.pi)) > turns:
                self._cycle_frequency = cycle_integral / cycle_time
                cycle_integral = cycle_time = 0.0
        self._cycle_integral, self._cycle_time = cycle_integral, cycle_time
        self._phi, self._omega, self._last = phi % (2 * math.pi), omega, y
        return self.estimate()

    def run(self, samples: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Feed a whole sampled signal; returns per-sample estimates and frequencies.

        Parameters
        ----------
        samples : ndarray, shape (n,)
        dt : float
            Sample period (s).

        Returns
        -------
        (estimates, frequencies, cycle_frequencies) : tuple of ndarray, each shape (n,)
            Estimate, raw ``W`` and :attr:`cycle_frequency` after each sample.
        """
        samples = np.asarray(samples, dtype=np.float64).ravel()
        est, freq, cycle = np.empty(samples.size), np.empty(samples.size), np.empty(samples.size)
        for k, value in enumerate(samples):
            est[k] = self.step(value, dt)
            freq[k] = self._omega
            cycle[k] = self._cycle_frequency
        return est, freq, cycle
