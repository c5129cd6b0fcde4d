"""Exact step maps of the rhythmic part of a UPG (amplitude-normalised Hopf oscillators).

Each oscillator ``i`` of a joint lives in coordinates centred on the discrete
output ``y``: ``x_i - y = r_i cos(theta_i)``, ``z_i = r_i sin(theta_i)``. In polar
form the dynamics this project integrates are::

    rho_i' = c (A_i(t) - rho_i)                 # smoothed amplitude target
    r_i'   = a (rho_i - r_i)                    # radial relaxation onto the cycle
    theta_i' = w_i + kappa sin(psi_i - theta_i) # phase-locked to the clock
    psi_i  = freq_ratio_i * phi_c + phase_i,  phi_c' = omega (times tempo)
    output = y + sum_i r_i cos(theta_i)

Deviations from ``upg-equations.md``, and why:

* **Radial law.** The seed's Hopf ``r' = a r (m - r^2)`` with ``m = rho^2`` has a
  convergence rate ``2 a m`` that grows with the square of the amplitude
  (amplitudes here are tens of degrees: stiff). The seed's ``A/|mu|`` factor
  normalises it; the normalised form linearised about its cycle is
  ``r' = 2a (rho - r)``. We use the linear law ``r' = a (rho - r)`` globally: the
  same circular limit cycle of radius ``rho`` and an amplitude-independent rate
  ``a``, but (i) it has no singularity at ``rho = 0`` and no unstable origin, so
  a rhythm switched on from 0 needs no seed and an amplitude of 0 decays
  smoothly to the offset (the role of ``m < 0`` in the seed); (ii) it is exactly
  integrable; (iii) ``r`` is a *linear* filter of the amplitude schedule.
* **Smoothing the amplitude, not m = mu.** ``rho' = c (A - rho)`` smooths the
  amplitude itself, so ``rho`` and ``r`` stay linear in the schedule ``A_k`` and a
  learner can solve for amplitudes by least squares.
* **Coupling.** The seed couples oscillator pairs with ``eps_ij`` rotation terms;
  here every oscillator is locked to one shared clock (the paper's coupling
  step with the clock as the common partner), in phase form with gain
  ``kappa``: the phase error ``delta = theta - psi`` obeys ``delta' = -kappa sin(delta)``,
  integrated exactly as ``tan(delta/2) -> tan(delta/2) e^{-kappa t}``.

Exact step maps over a step ``t`` with the target ``A`` held (the player applies
them to ``r - A``, ``rho - A`` and ``tan(delta/2)``)::

    rho - A  <-  (rho - A) e^{-c t}
    r - A    <-  (r - A) e^{-a t} + (rho - A) cascade_gain(a, c, t)
    tan(delta/2) <- tan(delta/2) e^{-kappa t}
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) into ``[-pi, pi)``; any shape."""
    return (np.asarray(angle) + np.pi) % TWO_PI - np.pi


def cascade_gain(a: np.ndarray, c: np.ndarray, step: np.ndarray) -> np.ndarray:
    """``a (e^{-c t} - e^{-a t}) / (a - c)``: how much of ``rho - A`` reaches ``r`` in one step.

    Stable for ``a == c`` (limit ``a t e^{-a t}``). Arguments broadcast; returns their shape.
    """
    a = np.asarray(a, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    step = np.asarray(step, dtype=np.float64)
    x = (a - c) * step
    safe = np.where(np.abs(x) > 1e-12, x, 1.0)
    phi1 = np.where(np.abs(x) > 1e-12, -np.expm1(-safe) / safe, 1.0 - 0.5 * x)  # (1 - e^{-x}) / x
    return a * step * np.exp(-c * step) * phi1


def radius_step_response(a: np.ndarray, c: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """Response of ``r`` to a unit step of ``A`` at lag 0, from rest (``r = rho = 0``).

    ``1 - (a e^{-c t} - c e^{-a t}) / (a - c)`` for ``t >= 0`` and 0 before; written as
    ``1 - e^{-a t} - cascade_gain(a, c, t)`` so that ``a == c`` is exact too.
    Arguments broadcast; ``lag`` in seconds.
    """
    lag = np.asarray(lag, dtype=np.float64)
    t = np.maximum(lag, 0.0)
    a = np.asarray(a, dtype=np.float64)
    resp = 1.0 - np.exp(-a * t) - cascade_gain(a, c, t)
    return np.where(lag > 0.0, resp, 0.0)
