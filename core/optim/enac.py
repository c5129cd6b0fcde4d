"""NLUPGNN: the paper's learner (its Algorithm 2) with episodic Natural Actor-Critic (its Algorithm 3).

The structure is the one every learner shares (:func:`core.optim.compact.find_structure`:
one clock for the body, the loop, the goal-change times and ramps). Inside it,
per joint (all joints advance in lock-step so their episodes share one batched rollout):

1. **Extract the offset.** The discrete part's goals (at the structure's few
   change points) by linear least squares through its exactly linear
   response. (The paper removes a constant offset; these clips rest, raise,
   wave and lower, so the offset is a few goals.) Each joint's stiffness is
   part of its offset: picked from the structure's grid by the same least
   squares, as the fast learner picks it, and picked again when the offset
   is back-fitted (step 4).
2. **Train one UPG unit on the residual** with eNAC: a unit is the oscillator
   at one harmonic of the clock, ``(phase, amplitude)`` inside the loop,
   started from the residual's spectral line at that harmonic. Each iteration
   draws ``episodes`` parameter sets ``theta_e = theta + sigma * eps_e``
   (Gaussian exploration, scaled coordinates), rolls them out, takes
   ``R_e = -NRMSE%`` and ``psi_e = grad log pi = eps_e / sigma`` and solves
   ``[w; J] = argmin ||[psi_e^T, 1] [w; J] - R_e||``; ``w`` is the natural
   gradient (for this policy the Fisher matrix is ``I / sigma^2``) and ``J``
   the baseline. ``theta += alpha * w``, the step capped at ``max_step``; the
   best parameter set seen is kept.
3. **Subtract, train the next unit on what remains**; a unit is kept if it
   lowers the joint's error by at least ``min_gain`` (relative): the network
   size is searched (harmonic 1, then 2, ... up to ``max_oscillators``).
4. **Sum and test**: the offset goals are re-solved on what the units leave
   (one back-fitting pass), the whole network is rolled out and scored.
5. **Coupling**: every oscillator is locked to the shared clock at an integer
   harmonic; ``meta["coupling"]`` lists, for each pair of units of the same
   harmonic on different joints, the phase offset ``theta_ij`` the coupling terms hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.optim.base import Learner, LearnerSettings, register_learner
from core.optim.compact import find_structure, structure_settings
from core.optim.compact_fit import (bounded_least_squares, build_compact_motion, goal_bounds, goal_value_columns,
                                   joints_out_of_loop, oscillators_carry_posture)
from core.optim.compact_layout import CompactLayout
from core.optim.structure import goal_step_basis, loop_envelope


@dataclass
class ENACSettings(LearnerSettings):
    """NLUPGNN / eNAC settings (the structure fields come from :class:`LearnerSettings`).

    Attributes
    ----------
    episodes : int
        Rollouts per eNAC iteration (per joint).
    iterations : int
        eNAC iterations per unit.
    sigma : float
        Exploration standard deviation (scaled parameter units).
    alpha : float
        Learning rate on the natural gradient.
    max_step : float
        Cap on the update's norm (scaled units).
    min_gain : float
        Relative error reduction a unit must bring to be kept.
    ridge : float
        Ridge penalty of the offset least squares.
    """

    episodes: int = 16
    iterations: int = 40
    sigma: float = 0.15
    alpha: float = 1.0
    max_step: float = 0.3
    min_gain: float = 0.05
    ridge: float = 1e-4


def enac_gradient(psi: np.ndarray, returns: np.ndarray) -> tuple[np.ndarray, float]:
    """Episodic natural actor-critic estimate.

    Parameters
    ----------
    psi : ndarray, shape (E, dim)
        ``sum_t grad_theta log pi`` per episode.
    returns : ndarray, shape (E,)
        Return per episode.

    Returns
    -------
    w : ndarray, shape (dim,)
        Natural gradient.
    baseline : float
        ``J``, the value of the current policy.
    """
    phi = np.column_stack([psi, np.ones(len(returns))])
    sol, *_ = np.linalg.lstsq(phi, returns, rcond=None)
    return sol[:-1], float(sol[-1])


class UnitSearch:
    """eNAC over one unit's scaled parameters ``z`` (theta = z * scale)."""

    def __init__(self, z0: np.ndarray, rng: np.random.Generator, s: ENACSettings) -> None:
        self.z, self.rng, self.s = z0.copy(), rng, s
        self.best_z, self.best_r = z0.copy(), -np.inf

    def ask(self) -> np.ndarray:
        """Episode parameters, shape (E, dim); the first is the current mean (eps = 0)."""
        self.eps = self.rng.normal(size=(self.s.episodes, self.z.size))
        self.eps[0] = 0.0
        return self.z[None, :] + self.s.sigma * self.eps

    def tell(self, returns: np.ndarray) -> None:
        k = int(np.argmax(returns))
        if returns[k] > self.best_r:
            self.best_r, self.best_z = float(returns[k]), self.z + self.s.sigma * self.eps[k]
        w, _ = enac_gradient(self.eps / self.s.sigma, returns)
        step = self.s.alpha * w
        norm = np.linalg.norm(step)
        if norm > self.s.max_step:
            step *= self.s.max_step / norm
        self.z = self.z + step


@register_learner
class ENACLearner(Learner):
    """NLUPGNN (see module docstring)."""

    name = "enac"
    Settings = ENACSettings

    def _fit(self, problem, reporter, rng, st=None):
        s: ENACSettings = self.settings
        st = find_structure(problem, s) if st is None else st
        lay = CompactLayout(st, s.d, s.a, s.c, s.dt)
        times = problem.times
        moving = [j for j in problem.joints if j.range_deg > 1e-9]
        const = [(j.name, float(j.values[j.valid].mean())) for j in problem.joints if j.range_deg <= 1e-9]
        if not moving:
            return lay.motion([], np.zeros((0, lay.dim)), problem.duration, s, const)
        env = loop_envelope(times, st.loop_start, st.loop_end, s.a, s.c) if st.has_loop else np.zeros_like(times)
        # Each joint's discrete stiffness is part of its offset: picked from the structure's grid by
        # the offset's least squares, as the fast learner picks it (one stiffness for every joint
        # left a slow shoulder and a quick elbow each with the other's response).
        steps = {b: goal_value_columns(goal_step_basis(times, st.goal_times, b, s.d, s.dt, st.ramps))
                 for b in structure_settings(s).stiffness_grid}
        stiffness, discs, offsets = [], [], []
        for j in moving:
            b, disc, coef = self._offset_at_best_stiffness(steps, j.values, j, times, st.goal_times)
            stiffness.append(b)
            discs.append(disc)
            offsets.append(coef)
        residual = [j.values - disc @ c for j, disc, c in zip(moving, discs, offsets)]
        err = np.array([_nrmse(r, j) for r, j in zip(residual, moving)])
        reporter(float(np.mean(err)), {}, {}, stage="offset")   # a cancel stops before any unit is trained
        units = [np.zeros((lay.n_osc, 2)) for _ in moving]      # per joint: (phase, amplitude) per harmonic
        active = list(range(len(moving))) if st.has_loop else []
        for h in range(1, lay.n_osc + 1):
            if not active:
                break
            found = self._train_units(lay, times, env, h, [residual[k] for k in active],
                                      [moving[k] for k in active], rng, reporter)
            for k, unit in zip(active, found):
                out = _unit_output(lay, times, h, unit[None])[0]
                new_err = _nrmse(residual[k] - out, moving[k])
                if new_err <= (1.0 - s.min_gain) * err[k]:
                    units[k][h - 1] = unit
                    residual[k] = residual[k] - out
                    err[k] = new_err
        outputs, still = [], set()
        for k, j in enumerate(moving):
            osc = sum((_unit_output(lay, times, h + 1, units[k][h][None])[0] for h in range(lay.n_osc)),
                      np.zeros_like(times))
            if st.has_loop and np.any(units[k][:, 1] != 0) and oscillators_carry_posture(j, times, osc, env > 0.5,
                                                                                         st.omega):
                # units that fit a posture change would swing the joint for as long as the loop is held
                units[k][:] = 0.0
                osc = np.zeros_like(times)
                still.add(k)
            outputs.append(osc)
        if st.has_loop and not any(np.any(u[:, 1] != 0) for u, j in zip(units, moving) if j.scored):
            # no scored joint keeps a unit (they carried posture changes): no loop, and goals free to
            # change anywhere
            return self._fit(problem, reporter, rng, find_structure(problem, s, allow_loop=False))
        thetas, losses = [], []
        for k, j in enumerate(moving):
            osc = outputs[k]
            # back-fit the offset (and its stiffness) on what the units leave
            rest = j.values - osc
            b, disc, coef = self._offset_at_best_stiffness(steps, rest, j, times, st.goal_times, bounds_of=j.values)
            stiffness[k] = b
            theta = np.concatenate([coef, units[k][:, 0], units[k][:, 1]])
            thetas.append(theta)
            losses.append(_nrmse(rest - disc @ coef, j))
        # a joint out of the loop gets goal changes of its own (by the same least squares as the
        # offset) where its units carried a posture change, or where it has none and they pay
        fits = [lay.joint_fit(j.name, th, loss, b) for j, th, loss, b in zip(moving, thetas, losses, stiffness)]
        for k in still:
            fits[k].posture_in_loop = True
        motion = build_compact_motion(st, joints_out_of_loop(problem, s, st, fits), problem.duration, s, const)
        motion.meta["coupling"] = _coupling(motion)
        return motion

    def _offset(self, disc: np.ndarray, values: np.ndarray, valid: np.ndarray, scale: float, times: np.ndarray,
                goal_times: np.ndarray, bounds_of: np.ndarray | None = None) -> np.ndarray:
        """``[y0, goals]`` (deg) by ridge least squares through the discrete part's linear response.

        Within the fast learner's bounds (:func:`~core.optim.compact_fit.goal_bounds`, from the
        samples of ``bounds_of``, default ``values``): unbounded, the ridge pulled an initial value the
        data barely saw (the tracker found the arm late) to 0 degrees, far below anything performed.
        """
        lo, hi = goal_bounds(values if bounds_of is None else bounds_of, valid, scale, times, goal_times)
        coef = bounded_least_squares(disc[valid], values[valid] / scale, lo, hi, self.settings.ridge)
        return coef * scale

    def _offset_at_best_stiffness(self, steps: dict, values: np.ndarray, joint, times: np.ndarray,
                                  goal_times: np.ndarray, bounds_of: np.ndarray | None = None):
        """``(stiffness, discrete columns, [y0, goals])`` of the grid stiffness whose offset fits ``values`` best.

        ``steps`` maps each stiffness to its goal-value columns, shape (n, 1 + K); the error is
        the squared residual (deg^2) over the joint's valid samples.
        """
        best = None
        for b, disc in steps.items():
            coef = self._offset(disc, values, joint.valid, joint.range_deg, times, goal_times, bounds_of=bounds_of)
            r = (values - disc @ coef)[joint.valid]
            if best is None or float(r @ r) < best[0]:
                best = (float(r @ r), b, disc, coef)
        return best[1:]

    def _train_units(self, lay: CompactLayout, times: np.ndarray, env: np.ndarray, h: int, residuals: list,
                     joints: list, rng: np.random.Generator, reporter) -> list[np.ndarray]:
        """One eNAC search per joint for its unit at harmonic ``h``; returns each joint's best (phase, amplitude)."""
        s: ENACSettings = self.settings
        searches, scales = [], []
        for r, j in zip(residuals, joints):
            start = _spectral_start(r, j.valid, env, h * lay.structure.omega, times)
            scale = np.array([1.0, 0.5 * j.range_deg])
            searches.append(UnitSearch(start / scale, rng, s))
            scales.append(scale)
        for it in range(s.iterations):
            zs = [srch.ask() for srch in searches]
            theta = np.concatenate([z * sc for z, sc in zip(zs, scales)])
            out = _unit_output(lay, times, h, theta)
            start = 0
            for srch, r, j in zip(searches, residuals, joints):
                pred = out[start:start + s.episodes]
                start += s.episodes
                e = pred[:, j.valid] - r[j.valid][None, :]
                srch.tell(-100 * np.sqrt(np.mean(e * e, axis=1)) / j.range_deg)
            best = [srch.best_z * sc for srch, sc in zip(searches, scales)]
            reporter(float(np.mean([-srch.best_r for srch in searches])),
                     {j.name: [h * lay.structure.omega / (2 * np.pi)] for j in joints},
                     {j.name: [float(abs(b[1]))] for j, b in zip(joints, best)},
                     stage=f"unit {h}", rollouts=(it + 1) * s.episodes)
        return [srch.best_z * sc for srch, sc in zip(searches, scales)]


def _unit_output(lay: CompactLayout, times: np.ndarray, h: int, units: np.ndarray) -> np.ndarray:
    """Outputs of P units ``(phase, amplitude)`` at harmonic ``h`` (the rollout's closed form), shape (P, n)."""
    from core.upg.rollout import rhythmic_batch

    p = units.shape[0]
    amp_times, on = lay.amp_schedule()
    amps = np.abs(units[:, 1])[:, None, None] * on[None, None, :]
    return rhythmic_batch(np.full(p, lay.structure.omega), np.full((p, 1), float(h)), units[:, :1].copy(),
                          amp_times, np.ascontiguousarray(amps), np.full(p, lay.a), np.full(p, lay.c), times)


def _nrmse(residual: np.ndarray, joint) -> float:
    v = joint.valid
    return float(100 * np.sqrt(np.mean(residual[v] ** 2)) / joint.range_deg)


def _spectral_start(residual: np.ndarray, valid: np.ndarray, env: np.ndarray, omega: float,
                    times: np.ndarray) -> np.ndarray:
    """A unit's start ``[phase, amplitude]``: the residual's spectral line at ``omega`` inside the loop.

    ``r ~ A env cos(w t + phase)``: the envelope-weighted correlations with
    ``cos`` and ``sin`` (a spectral estimate, not a least-squares fit: the eNAC
    search does the fitting).
    """
    w = env[valid]
    t, r = times[valid], residual[valid]
    norm = max(float(np.sum(w * w)) / 2.0, 1e-12)
    cos_c = float(np.sum(w * r * np.cos(omega * t))) / norm
    sin_c = float(np.sum(w * r * np.sin(omega * t))) / norm
    return np.array([np.arctan2(-sin_c, cos_c), np.hypot(cos_c, sin_c)])


def _coupling(motion) -> list[dict]:
    """Phase offsets theta_ij between units of the same harmonic on different joints."""
    out = []
    units = [(j.name, float(r), float(p)) for j in motion.joints
             for r, p in zip(j.rhythmic.freq_ratio, j.rhythmic.phase)]
    for i in range(len(units)):
        for k in range(i + 1, len(units)):
            (ni, ri, pi), (nk, rk, pk) = units[i], units[k]
            if ni != nk and ri == rk:
                out.append({"from": nk, "to": ni, "freq_ratio": ri,
                            "theta": float((pi - pk + np.pi) % (2 * np.pi) - np.pi)})
    return out
