"""Linear pieces of the UPG response, used by the fast learner and the offset stage of NLUPGNN.

For fixed constants the discrete output is exactly linear in ``(y0, goals)``:
``y(t) = y0 * phi_0(t) + sum_k goals[k] * phi_k(t)`` (Euler integration is
linear too), so its basis is computed once per clip by one batched rollout.
The rhythmic part is, in the closed form the UPG module guarantees,
``sum_i rho_i(t) cos(h_i omega t + phase_i)`` with ``rho`` the amplitude
schedule passed through the lags c then a (exactly what the rollout computes),
linear in the knot amplitudes for fixed frequency and phase.

:class:`LinearSolver` holds one clip's bases and does the fast learner's
solves: joint (goals and oscillators), rhythm only (oscillators on a
band-passed wave) and the final bounded solve.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import lsq_linear

from core.optim.parametrisation import Layout


def discrete_basis(layout: Layout, times: np.ndarray) -> np.ndarray:
    """Columns ``[phi_0, phi_1 .. phi_K]`` of the discrete response, shape (n_times, K + 1).

    ``phi_k`` is the rollout for goal k = 1 (others 0) from y0 = 0; ``phi_0``
    (the y0 response) is ``1 - sum_k phi_k`` by shift invariance.
    """
    disc = replace(layout, n_osc=0)
    k = disc.n_goals
    theta = np.zeros((k, disc.dim))
    theta[:, disc.s_goals] = np.eye(k)
    phi = disc.rollout(theta, times).T
    return np.column_stack([1.0 - phi.sum(axis=1), phi])


def amplitude_basis(layout: Layout, times: np.ndarray) -> np.ndarray:
    """Radius responses ``s_k(t)`` to a unit amplitude at knot k only, shape (n_times, Ka).

    Exact, as :func:`core.upg.rollout.rhythmic_batch` computes the radius:
    ``r = A_0 + sum_{k>=1} (A_k - A_{k-1}) R(t - t_k)`` with ``R`` the
    cascade's step response, so ``s_k = [k == 0] + R(t - t_k) [k >= 1] - R(t - t_{k+1})``.
    """
    from core.upg.hopf import radius_step_response

    ka = layout.n_amp
    step = np.ones((len(times), ka))
    if ka > 1:
        step[:, 1:] = radius_step_response(layout.a, layout.c, times[:, None] - layout.amp_times[None, 1:])
    basis = step.copy()
    basis[:, :-1] -= step[:, 1:]
    return basis


def rhythmic_columns(amp: np.ndarray, times: np.ndarray, omega: np.ndarray, n_harm: int) -> np.ndarray:
    """Free-phase rhythmic design columns for several frequencies at once.

    Parameters
    ----------
    amp : ndarray, shape (n, Ka)
    times : ndarray, shape (n,)
    omega : ndarray, shape (F,)
    n_harm : int

    Returns
    -------
    ndarray, shape (F, n, 2 * n_harm * Ka)
        For harmonic h and knot k: ``s_k cos(h w t)`` then ``s_k sin(h w t)``.
    """
    h = np.arange(1, n_harm + 1)
    arg = omega[:, None, None] * h[None, None, :] * times[None, :, None]  # (F, n, H)
    cos, sin = np.cos(arg), np.sin(arg)
    cols = np.concatenate([cos[..., None] * amp[None, :, None, :], sin[..., None] * amp[None, :, None, :]], axis=3)
    # order (F, n, H, 2, Ka) -> flatten per harmonic: [cos knots, sin knots]
    return cols.reshape(len(omega), len(times), 2 * n_harm * amp.shape[1])


def fixed_phase_columns(amp: np.ndarray, times: np.ndarray, omega: float, phase: np.ndarray) -> np.ndarray:
    """Columns ``s_k(t) cos(h omega t + phase_h)``, shape (n, H * Ka), harmonic-major."""
    h = np.arange(1, len(phase) + 1)
    wave = np.cos(omega * h[None, :] * times[:, None] + phase[None, :])  # (n, H)
    return (wave[:, :, None] * amp[:, None, :]).reshape(len(times), -1)


def ridge_solve_batch(a: np.ndarray, y: np.ndarray, ridge: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ridge least squares for a stack of design matrices and several right-hand sides.

    Parameters
    ----------
    a : ndarray, shape (F, n, p)
    y : ndarray, shape (n, G)
        G targets sharing the design (joints with the same valid samples).
    ridge : ndarray, shape (p,) or (p, p)
        Diagonal penalty per column, or a full (symmetric) penalty matrix.

    Returns
    -------
    coef : ndarray, shape (F, p, G)
    sse : ndarray, shape (F, G)
        Residual sum of squares (without the penalty).
    """
    at = a.transpose(0, 2, 1)
    ata = at @ a + (np.diag(ridge) if np.ndim(ridge) == 1 else ridge)[None]
    coef = np.linalg.solve(ata, at @ y[None])
    res = y[None] - a @ coef
    return coef, np.sum(res * res, axis=1)


def second_difference(n: int) -> np.ndarray:
    """Second-difference operator ``(D g)_k = g_k - 2 g_{k+1} + g_{k+2}``, shape (max(n - 2, 0), n)."""
    d = np.zeros((max(n - 2, 0), n))
    for k in range(n - 2):
        d[k, k:k + 3] = (1.0, -2.0, 1.0)
    return d


def phase_from_free(coef_cos: np.ndarray, coef_sin: np.ndarray) -> tuple[float, np.ndarray]:
    """Best shared phase and non-negative knot amplitudes from free cos/sin coefficients.

    ``alpha_k cos(x) + beta_k sin(x) ~ A_k cos(x + phase)`` with
    ``(alpha_k, beta_k) ~ A_k (cos phase, -sin phase)``: the principal direction
    of the Ka points, signed so that most amplitude is positive.

    Parameters
    ----------
    coef_cos, coef_sin : ndarray, shape (Ka,)

    Returns
    -------
    phase : float
    amplitudes : ndarray, shape (Ka,), >= 0
    """
    pts = np.column_stack([coef_cos, -coef_sin])
    if not np.any(pts):
        return 0.0, np.zeros(len(coef_cos))
    _, _, vt = np.linalg.svd(pts, full_matrices=False)
    u = vt[0]
    proj = pts @ u
    if proj.sum() < 0:
        u, proj = -u, -proj
    return float(np.arctan2(u[1], u[0])), np.maximum(proj, 0.0)


class LinearSolver:
    """Per-clip linear bases, solving the linear part of one joint for given (omega, phases).

    The penalty of every solve is ``n_valid * (ridge |x|^2 + smoothness |D goals|^2)``
    with ``D`` the goals' second differences (on range-scaled data).
    """

    def __init__(self, layout: Layout, times: np.ndarray, ridge: float, smoothness: float = 0.0) -> None:
        self.layout = layout
        self.times = times
        self.disc = discrete_basis(layout, times)  # (n, K+1)
        self.amp = amplitude_basis(layout, times)  # (n, Ka)
        self.ridge = ridge
        k1 = self.disc.shape[1]
        self._smooth_rows = np.zeros((0, k1))
        if smoothness > 0 and layout.n_goals > 2:
            self._smooth_rows = np.sqrt(smoothness) * np.column_stack(
                [np.zeros(layout.n_goals - 2), second_difference(layout.n_goals)])

    def penalty_rows(self, n_valid: int, n_cols: int) -> np.ndarray:
        """``R`` with ``R^T R`` the penalty of a solve over ``n_cols`` columns, shape (rows, n_cols)."""
        k1 = self.disc.shape[1]
        smooth = np.zeros((self._smooth_rows.shape[0], n_cols))
        smooth[:, :k1] = self._smooth_rows
        return np.sqrt(n_valid) * np.vstack([np.sqrt(self.ridge) * np.eye(n_cols), smooth])

    def penalty(self, n_valid: int, n_cols: int) -> np.ndarray:
        """The penalty matrix ``R^T R``, shape (n_cols, n_cols)."""
        r = self.penalty_rows(n_valid, n_cols)
        return r.T @ r

    def free_phase(self, values: np.ndarray, valid: np.ndarray, omegas: np.ndarray):
        """Ridge solve for every omega and every target column.

        Parameters
        ----------
        values : ndarray, shape (n_valid, G)
            Scaled targets of G joints that share the valid mask ``valid``.
        valid : ndarray of bool, shape (n,)
        omegas : ndarray, shape (F,)

        Returns
        -------
        coef : ndarray, shape (F, p, G)
        sse : ndarray, shape (F, G)
        """
        n_osc = self.layout.n_osc
        t = self.times[valid]
        rhy = rhythmic_columns(self.amp[valid], t, omegas, n_osc)
        d = np.broadcast_to(self.disc[valid], (len(omegas),) + self.disc[valid].shape)
        a = np.concatenate([d, rhy], axis=2)
        return ridge_solve_batch(a, values, self.penalty(int(valid.sum()), a.shape[2]))

    def design(self, valid: np.ndarray, omega: float, phase: np.ndarray) -> np.ndarray:
        """Fixed-phase design matrix ``[discrete basis, amplitude columns]`` on valid rows."""
        cols = [self.disc[valid]]
        if self.layout.n_osc:
            cols.append(fixed_phase_columns(self.amp[valid], self.times[valid], omega, phase))
        return np.concatenate(cols, axis=1)

    def ridge_residual(self, values: np.ndarray, valid: np.ndarray, scale: float, omega: float,
                       phase: np.ndarray) -> np.ndarray:
        """Scaled residual of the unbounded ridge solve for fixed (omega, phases), shape (n_valid,)."""
        a = self.design(valid, omega, phase)
        y = values[valid] / scale
        coef = np.linalg.solve(a.T @ a + self.penalty(int(valid.sum()), a.shape[1]), a.T @ y)
        return y - a @ coef

    def predict(self, theta: np.ndarray) -> np.ndarray:
        """Response of one joint's theta at every sample time, shape (n,): equals the rollout."""
        lay = self.layout
        y0, goals, omega, phase, amps = (v[0] for v in lay.unpack(theta[None]))
        out = self.disc @ np.concatenate([[y0], goals])
        if lay.n_osc:
            out = out + fixed_phase_columns(self.amp, self.times, float(omega), phase) @ amps.reshape(-1)
        return out

    def bounded(self, values: np.ndarray, valid: np.ndarray, scale: float, omega: float,
                phase: np.ndarray) -> tuple[np.ndarray, float]:
        """Goals free, amplitudes >= 0, for fixed omega and phases; returns (theta, sse on scaled data)."""
        lay = self.layout
        a = self.design(valid, omega, phase)
        y = values[valid] / scale
        k1 = self.disc.shape[1]
        coef = nonneg_tail_solve(a, y, self.penalty_rows(int(valid.sum()), a.shape[1]), k1)
        x = coef * scale
        res = a @ coef - y
        theta = lay.pack(x[0], x[1:k1], omega, phase, x[k1:].reshape(lay.n_osc, lay.n_amp))
        return theta, float(res @ res)

    # -- rhythm first: the oscillators fit the band-passed demonstration, the goals what is left

    def rhythm_free_phase(self, wave: np.ndarray, valid: np.ndarray, omegas: np.ndarray, n_harm: int | None = None):
        """Ridge solve of rhythmic columns only, for every omega and target column.

        Parameters
        ----------
        wave : ndarray, shape (n_valid, G)
            Scaled band-passed targets of G joints sharing ``valid``.
        valid : ndarray of bool, shape (n,)
        omegas : ndarray, shape (F,)
        n_harm : int, optional
            Harmonics to fit (default: all M).

        Returns
        -------
        coef : ndarray, shape (F, 2 n_harm, G)
            ``[cos, sin]`` coefficients of each harmonic at constant amplitude.
        sse : ndarray, shape (F, G)
        """
        n_harm = self.layout.n_osc if n_harm is None else n_harm
        # one constant amplitude: free cos/sin per amplitude knot could turn the phase from knot
        # to knot and so fit a wave at a wrong frequency about as well as at the right one
        rhy = rhythmic_columns(np.ones((int(valid.sum()), 1)), self.times[valid], omegas, n_harm)
        poly = self._trend(valid)
        a = np.concatenate([rhy, np.broadcast_to(poly, (len(omegas),) + poly.shape)], axis=2)
        coef, sse = ridge_solve_batch(a, wave, np.full(a.shape[2], self.ridge * valid.sum()))
        return coef[:, :rhy.shape[2]], sse

    def _trend(self, valid: np.ndarray) -> np.ndarray:
        """Cubic trend columns on the valid samples, shape (n_valid, 4).

        They take the band-pass's edge distortion and what is left of the
        offset, which would otherwise bias the frequency low.
        """
        t = self.times[valid]
        span = max(float(self.times[-1]), 1e-9)
        return np.vander(2 * t / span - 1, 4)

    def rhythm_residual(self, wave: np.ndarray, valid: np.ndarray, omega: float, phase: np.ndarray) -> np.ndarray:
        """Residual of the ridge solve of the scaled wave ``wave`` (n_valid,) by the fixed-phase oscillators."""
        a = np.concatenate([fixed_phase_columns(self.amp[valid], self.times[valid], omega, phase),
                            self._trend(valid)], axis=1)
        coef = np.linalg.solve(a.T @ a + self.ridge * valid.sum() * np.eye(a.shape[1]), a.T @ wave)
        return wave - a @ coef

    def wave_amplitudes(self, wave: np.ndarray, valid: np.ndarray, omega: float, phase: np.ndarray) -> np.ndarray:
        """Amplitudes >= 0 (scaled units) of the fixed-phase oscillators fitted to the scaled wave, shape (M Ka,)."""
        cols = fixed_phase_columns(self.amp[valid], self.times[valid], omega, phase)
        trend = self._trend(valid)
        a = np.concatenate([trend, cols], axis=1)
        coef = nonneg_tail_solve(a, wave, np.sqrt(self.ridge * valid.sum()) * np.eye(a.shape[1]), trend.shape[1])
        return coef[trend.shape[1]:]

    def refit_with_prior(self, values: np.ndarray, valid: np.ndarray, scale: float, omega: float,
                         phase: np.ndarray, prior_amps: np.ndarray, prior_weight: float) -> np.ndarray:
        """Goals and amplitudes >= 0 fitted together, amplitudes held near ``prior_amps``; theta (dim,).

        Minimises ``|y - D g - R A|^2 + penalty + prior_weight n_valid |A - prior_amps|^2``
        on scaled data (``prior_amps`` scaled too, shape (M Ka,)); ``prior_weight`` 0
        is the plain bounded solve.
        """
        lay = self.layout
        y = values[valid] / scale
        a = self.design(valid, omega, phase)
        k1 = self.disc.shape[1]
        n_valid = int(valid.sum())
        prior = np.sqrt(prior_weight * n_valid) * np.eye(a.shape[1])[k1:]
        rows = np.vstack([self.penalty_rows(n_valid, a.shape[1]), prior])
        target = np.concatenate([np.zeros(rows.shape[0] - prior.shape[0]), prior[:, k1:] @ prior_amps])
        x = nonneg_tail_solve(a, y, rows, k1, target) * scale
        return lay.pack(x[0], x[1:k1], omega, phase, x[k1:].reshape(lay.n_osc, lay.n_amp))


def nonneg_tail_solve(a: np.ndarray, y: np.ndarray, pen_rows: np.ndarray, first_bounded: int,
                      pen_target: np.ndarray | None = None) -> np.ndarray:
    """Penalised least squares ``|a x - y|^2 + |pen_rows x - pen_target|^2`` with ``x[first_bounded:] >= 0``.

    Parameters
    ----------
    a : ndarray, shape (n, p)
    y : ndarray, shape (n,)
    pen_rows : ndarray, shape (r, p)
    first_bounded : int
        Coefficients from this index on are kept >= 0.
    pen_target : ndarray, shape (r,), optional
        Default 0.

    Returns
    -------
    ndarray, shape (p,)
    """
    n_lin = a.shape[1]
    pen_target = np.zeros(pen_rows.shape[0]) if pen_target is None else pen_target
    ata, aty = a.T @ a + pen_rows.T @ pen_rows, a.T @ y + pen_rows.T @ pen_target
    free = np.ones(n_lin, dtype=bool)
    coef = np.zeros(n_lin)
    # drop the negative ones and re-solve (a few passes settle it);
    # the exact bounded solver is the fallback if they do not
    for _ in range(4):
        coef[:] = 0.0
        coef[free] = np.linalg.solve(ata[np.ix_(free, free)], aty[free])
        negative = coef[first_bounded:] < 0
        if not negative.any():
            return coef
        free[first_bounded:] &= ~negative
    lower = np.full(n_lin, -np.inf)
    lower[first_bounded:] = 0.0
    a_aug = np.vstack([a, pen_rows])
    y_aug = np.concatenate([y, pen_target])
    return lsq_linear(a_aug, y_aug, bounds=(lower, np.inf), method="bvls").x
