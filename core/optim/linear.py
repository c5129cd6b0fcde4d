"""Linear pieces of the UPG response, used by the fast learner and the offset stage of NLUPGNN.

For fixed constants the discrete output is exactly linear in ``(y0, goals)``:
``y(t) = y0 * phi_0(t) + sum_k goals[k] * phi_k(t)`` (Euler integration is
linear too), so its basis is computed once per clip by one batched rollout.
The rhythmic part is, in the closed form the UPG module guarantees,
``sum_i rho_i(t) cos(h_i omega t + phase_i)`` with ``rho`` the amplitude
schedule passed through the lags c then a (exactly what the rollout computes),
linear in the knot amplitudes for fixed frequency and phase.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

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
    ridge : ndarray, shape (p,)
        Diagonal penalty per column.

    Returns
    -------
    coef : ndarray, shape (F, p, G)
    sse : ndarray, shape (F, G)
        Residual sum of squares (without the penalty).
    """
    at = a.transpose(0, 2, 1)
    ata = at @ a + np.diag(ridge)[None]
    coef = np.linalg.solve(ata, at @ y[None])
    res = y[None] - a @ coef
    return coef, np.sum(res * res, axis=1)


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
