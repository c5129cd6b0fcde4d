"""Adaptive-frequency oscillator pool (Righetti, Buchli, Ijspeert 2006; programmable CPG).

N Hopf oscillators each receive the same teaching error ``F = P_teach - sum alpha_i x_i``::

    x_i' = g (mu - r_i^2) x_i - w_i y_i + eps F + tau sin(T_i - phi_i)     (i >= 1)
    y_i' = g (mu - r_i^2) y_i + w_i x_i
    w_i' = -eps F y_i / r_i
    alpha_i' = eta x_i F
    phi_i' = sin(T_i - R_i - phi_i)                                       (i >= 1)
    R_i = sgn(x_i) arccos(-y_i / r_i),   T_i = (w_i / w_0) R_0

Each oscillator's frequency climbs onto one frequency component of the
teaching signal, ``alpha_i`` learns its amplitude and ``phi_i`` its phase relative
to oscillator 0, so the pool, run on its own afterwards, replays the signal
with its phases locked. Notation: ``upg-equations.md`` writes ``R_i`` both for
oscillator i's phase and, in the coupling term, for the *target* phase
``T_i = (w_i/w_0) R_0``; the drive must be at the target phase (a forcing at the
oscillator's own phase only shifts its frequency), which is what is used here.

The doc measured about 2,000 cycles to reach 1% with the classic demo constants;
the inner loop is compiled with numba when it is installed (pure Python
otherwise: the same code, about 50x slower).
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is optional: the kernel is plain Python that numba compiles as it is
    from numba import njit as _njit

    def _compile(func):
        return _njit(cache=True, fastmath=False)(func)

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised where numba is absent
    def _compile(func):
        return func

    HAVE_NUMBA = False


def _pool_kernel(signal, dt, x, y, w, alpha, phi, gamma, mu, eps, eta, tau, out):  # pragma: no cover - jitted
    """Euler-integrate the pool over ``signal`` (one sample per step) in place; ``out`` gets the pool output."""
    n = x.shape[0]
    dx = np.empty(n)
    dy = np.empty(n)
    for k in range(signal.shape[0]):
        learned = 0.0
        for i in range(n):
            learned += alpha[i] * x[i]
        out[k] = learned
        err = signal[k] - learned
        r0 = math.sqrt(x[0] * x[0] + y[0] * y[0])
        phase0 = math.copysign(math.acos(max(-1.0, min(1.0, -y[0] / r0))), x[0]) if r0 > 0 else 0.0
        for i in range(n):
            r2 = x[i] * x[i] + y[i] * y[i]
            r = math.sqrt(r2)
            radial = gamma * (mu - r2)
            dx[i] = radial * x[i] - w[i] * y[i] + eps * err
            dy[i] = radial * y[i] + w[i] * x[i]
            if i > 0:
                target = w[i] / w[0] * phase0
                own = math.copysign(math.acos(max(-1.0, min(1.0, -y[i] / r))), x[i]) if r > 0 else 0.0
                dx[i] += tau * math.sin(target - phi[i])
                phi[i] += dt * math.sin(target - own - phi[i])
            if r > 0:
                w[i] -= dt * eps * err * y[i] / r
            alpha[i] += dt * eta * x[i] * err
        for i in range(n):
            x[i] += dt * dx[i]
            y[i] += dt * dy[i]


_pool_kernel_fast = _compile(_pool_kernel)


class AdaptiveOscillatorPool:
    """A pool of adaptive-frequency Hopf oscillators learning a periodic teaching signal.

    Parameters
    ----------
    frequencies : array_like, shape (N,)
        Initial angular frequencies (rad/s); oscillator 0 is the phase reference.
    gamma, mu, eps, eta, tau : float
        Radial gain, squared radius, coupling to the error, amplitude learning
        rate, phase-coupling gain (the classic demo: 8, 1, 0.9, 0.5, 2).
    """

    def __init__(self, frequencies, gamma: float = 8.0, mu: float = 1.0, eps: float = 0.9, eta: float = 0.5,
                 tau: float = 2.0) -> None:
        w = np.asarray(frequencies, dtype=np.float64)
        if w.ndim != 1 or w.size == 0 or np.any(w <= 0):
            raise ValueError("frequencies must be a non-empty 1-D array of positive angular frequencies")
        for name, value in (("gamma", gamma), ("mu", mu), ("eps", eps), ("eta", eta), ("tau", tau)):
            if not (math.isfinite(value) and value >= 0) or (name in ("gamma", "mu") and value == 0):
                raise ValueError(f"{name} must be a finite positive number, got {value!r}")
        self.gamma, self.mu, self.eps, self.eta, self.tau = gamma, mu, eps, eta, tau
        self.w = w.copy()
        n = w.size
        self.x = np.full(n, math.sqrt(mu))  # on the limit cycle, phase 0
        self.y = np.zeros(n)
        self.alpha = np.zeros(n)
        self.phi = np.zeros(n)

    def learn(self, signal: np.ndarray, dt: float) -> np.ndarray:
        """Feed a teaching signal sampled every ``dt`` seconds; returns the pool output per sample.

        Parameters
        ----------
        signal : ndarray, shape (n,)
        dt : float
            Integration step (s); Euler, so keep ``max(w) * dt`` small (<= 0.02).

        Returns
        -------
        ndarray, shape (n,)
            ``sum alpha_i x_i`` before each step.
        """
        signal = np.ascontiguousarray(signal, dtype=np.float64)
        if signal.ndim != 1:
            raise ValueError("signal must be 1-D")
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        out = np.empty(signal.size)
        _pool_kernel_fast(signal, float(dt), self.x, self.y, self.w, self.alpha, self.phi, float(self.gamma),
                          float(self.mu), float(self.eps), float(self.eta), float(self.tau), out)
        return out

    def replay(self, n_steps: int, dt: float) -> np.ndarray:
        """Run the pool on its own (no learning: eps = eta = 0); returns its output, shape (n_steps,)."""
        saved = self.eps, self.eta
        self.eps = self.eta = 0.0
        try:
            return self.learn(np.zeros(int(n_steps)), dt)
        finally:
            self.eps, self.eta = saved

    @property
    def frequencies(self) -> np.ndarray:
        """Learned angular frequencies (rad/s), shape (N,)."""
        return self.w.copy()

    def components(self, dt: float, cycles: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the pool has learned: each oscillator's frequency, amplitude and relative phase.

        A copy of the pool is replayed for ``cycles`` periods of oscillator 0 and each
        contribution ``alpha_i x_i(t)`` is fitted by least squares with
        ``A_i cos(w_i t + p_i)`` (the orbits are not quite circular under the phase
        drive, so ``|alpha_i| sqrt(mu)`` alone is off by a few percent).

        Returns
        -------
        frequencies : ndarray, shape (N,)
            Angular frequencies (rad/s).
        amplitudes : ndarray, shape (N,)
        relative_phases : ndarray, shape (N,)
            ``p_i - (w_i / w_0) p_0`` wrapped to ``[-pi, pi)``: for a teaching signal
            ``sum_k A_k cos(w_k t + p_k)`` with oscillator i on component k this is
            ``p_k - (w_k / w_1) p_1``, independent of when the replay starts.
        """
        ghost = AdaptiveOscillatorPool(self.w, self.gamma, self.mu, 0.0, 0.0, self.tau)
        ghost.x, ghost.y, ghost.alpha, ghost.phi = self.x.copy(), self.y.copy(), self.alpha.copy(), self.phi.copy()
        n_steps = max(int(cycles * 2 * np.pi / (self.w[0] * dt)), 8)
        xs = np.empty((n_steps, self.w.size))
        for k in range(n_steps):  # short: a few cycles, Python-level recording is fine
            xs[k] = ghost.x
            ghost.learn(np.zeros(1), dt)
        t = np.arange(n_steps) * dt
        amps, phases = np.empty(self.w.size), np.empty(self.w.size)
        for i, wi in enumerate(self.w):
            basis = np.column_stack([np.cos(wi * t), np.sin(wi * t)])
            (ca, sa), *_ = np.linalg.lstsq(basis, self.alpha[i] * xs[:, i], rcond=None)
            amps[i] = np.hypot(ca, sa)
            phases[i] = np.arctan2(-sa, ca)  # A cos(wt + p) = A cos p cos wt - A sin p sin wt
        rel = phases - self.w / self.w[0] * phases[0]
        return self.w.copy(), amps, (rel + np.pi) % (2 * np.pi) - np.pi
