"""Exact step maps of the discrete (goal-directed) part of a UPG.

The discrete part of one degree of freedom is (``../shared/docs/upg-equations.md``,
restoring sign, ``p = 1``)::

    h' = d (1 - h)                      # soft-start "go" signal, h(0) = 0
    y' = h^4 v
    v' = -(b^2/4) (y - g) - b v         # critically damped towards the goal g

``h`` has the closed form ``h = 1 - u`` with ``u = (1 - h0) exp(-d t)``. Over one
step the factor ``s = h^4`` is frozen at its *exact mean over the step* (computed
in closed form below), and the then linear system in ``(y - g, v)`` is advanced
with its exact matrix exponential. This is unconditionally stable for any step
and any ``b``; once ``h`` has saturated (``s == 1``) the step is exact, so the only
difference between step sizes is the soft start's first ``~5/d`` seconds.

Why no overshoot survives the discretisation: with ``e = y - g`` the wedge
``{e >= 0, -(b/2) e <= v <= 0}`` is invariant for *every* ``s`` in ``[0, 1]``
(on ``v = -(b/2) e`` one gets ``d/dt (v + (b/2) e) = (b^2/4)(1 - s) e >= 0``),
so the exact flow of each frozen-``s`` step maps it into itself: from rest the
output approaches its goal monotonically, whatever the step size.
"""

from __future__ import annotations

import numpy as np


def mean_h4(u0: np.ndarray, d: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Exact mean of ``h^4`` over a step, with ``h = 1 - u`` and ``u' = -d u``.

    Parameters
    ----------
    u0 : ndarray, any shape
        ``1 - h`` at the start of the step (``1`` at a soft start).
    d : ndarray, broadcastable
        Soft-start rate (1/s), positive.
    step : ndarray, broadcastable
        Step length (s), >= 0.

    Returns
    -------
    ndarray, broadcast shape
        ``(1/step) * integral of (1 - u)^4 dt`` over the step (``(1-u0)^4`` for a zero step).
    """
    x = np.asarray(d, dtype=np.float64) * np.asarray(step, dtype=np.float64)
    u0 = np.asarray(u0, dtype=np.float64)
    # (1-u)^4 = 1 - 4u + 6u^2 - 4u^3 + u^4 and mean(u^n) = u0^n (1 - e^{-n x}) / (n x);
    # -expm1(-n x)/x keeps full precision for tiny steps.
    safe_x = np.where(x > 0, x, 1.0)
    terms = np.zeros(np.broadcast(u0, x).shape)
    u_pow = np.ones_like(terms)
    for n, coef in ((1, -4.0), (2, 6.0), (3, -4.0), (4, 1.0)):
        u_pow = u_pow * u0
        ratio = np.where(x > 0, -np.expm1(-n * safe_x) / (n * safe_x), 1.0)
        terms = terms + coef * u_pow * ratio
    return 1.0 + terms


def transition(s: np.ndarray, b: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact step map of ``(e, v)`` for ``e' = s v, v' = -(b^2/4) e - b v`` (``e = y - g``).

    With ``A = [[0, s], [-b^2/4, -b]] = -(b/2) I + N`` and ``N^2 = q^2 I``,
    ``q = (b/2) sqrt(1 - s)``, ``exp(A t) = e^{-bt/2} (cosh(qt) I + t sinhc(qt) N)``.
    Eigenvalues are real and negative for ``0 <= s <= 1`` (over- to critically damped).

    Parameters
    ----------
    s, b, step : ndarray, broadcastable
        Frozen ``h^4`` in ``[0, 1]``, stiffness (1/s), step length (s).

    Returns
    -------
    (f11, f12, f21, f22) : tuple of ndarray, broadcast shape
        ``e_new = f11 e + f12 v``, ``v_new = f21 e + f22 v``.
    """
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    b = np.asarray(b, dtype=np.float64)
    step = np.asarray(step, dtype=np.float64)
    half_b = 0.5 * b
    qt = half_b * np.sqrt(1.0 - s) * step
    decay = np.exp(-half_b * step)
    cosh_part = decay * np.cosh(qt)
    # sinh(x)/x, with its series where x is tiny (cancellation-free)
    sinhc = np.where(qt > 1e-6, np.sinh(np.maximum(qt, 1e-6)) / np.maximum(qt, 1e-6), 1.0 + qt * qt / 6.0)
    sinh_part = decay * step * sinhc
    f11 = cosh_part + sinh_part * half_b
    f12 = sinh_part * s
    f21 = -sinh_part * half_b * half_b
    f22 = cosh_part - sinh_part * half_b
    return f11, f12, f21, f22


def saturated_transition(b: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`transition` for ``s = 1`` (critically damped), in its cheap closed form.

    ``exp(A t) = e^{-lt} [[1 + lt, t], [-l^2 t, 1 - lt]]`` with ``l = b/2``.

    Parameters
    ----------
    b : ndarray, any shape
        Stiffness (1/s).
    step : float
        Step length (s).

    Returns
    -------
    (f11, f12, f21, f22) : tuple of ndarray, shape of ``b``
    """
    lam = 0.5 * np.asarray(b, dtype=np.float64)
    lt = lam * step
    decay = np.exp(-lt)
    return decay * (1.0 + lt), decay * step, -decay * lam * lt, decay * (1.0 - lt)
