"""NLUPGNN: the paper's learner (its Algorithm 2) with episodic Natural Actor-Critic (its Algorithm 3).

Per joint (all joints advance in lock-step so their episodes share one batched rollout):

1. **Extract the offset.** Deviation from the paper, which removes a constant
   offset: these clips are not stationary (rest, raise, wave, lower), so the
   offset is the discrete part's goal schedule (knots ``offset_spacing_s``
   apart), solved by linear least squares through the discrete system's
   (exactly linear) response.
2. **Train one UPG unit on the residual** with eNAC: a unit is one Hopf
   oscillator ``(log omega, phase, amplitude schedule)``, started from the
   residual's spectral peak. Each iteration draws ``episodes`` parameter sets
   ``theta_e = theta + sigma * eps_e`` (Gaussian exploration in parameter
   space, scaled coordinates), rolls them out, takes ``R_e = -NRMSE%`` and
   ``psi_e = grad log pi = eps_e / sigma`` and solves the least-squares problem
   ``[w; J] = argmin ||[psi_e^T, 1] [w; J] - R_e||``; ``w`` is the natural
   gradient (for this policy the Fisher matrix is ``I / sigma^2``) and ``J``
   the baseline. Update ``theta += alpha * w``, the step capped at
   ``max_step`` (scaled units); the best parameter set seen is kept.
3. **Subtract, train the next unit on what remains**; units are added while
   one lowers the joint's error by at least ``min_gain`` (relative) and the
   joint has fewer than ``max_units``: the network size is searched.
4. **Sum and test**: the offset goals are re-solved on what the units leave
   (one back-fitting pass), the whole network is rolled out and scored.
5. **Coupling**: every oscillator is locked to the shared clock; its phase
   relation to the clock is its ``phase`` field, and ``meta["coupling"]``
   lists, for each pair of units of the same frequency ratio on different
   joints, the phase offset ``theta_ij`` that the coupling terms hold.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from core.optim.base import Learner, LearnerSettings, register_learner
from core.optim.linear import discrete_basis
from core.optim.parametrisation import Layout, constant_joint, knots
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart


@dataclass
class ENACSettings(LearnerSettings):
    """NLUPGNN / eNAC settings.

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
    max_units : int
        Most oscillator units per joint.
    min_gain : float
        Relative error reduction a unit must bring to be kept.
    ridge : float
        Ridge penalty of the offset least squares.
    goal_spacing_s : float
        Goal knots of the returned offset (back-fitted after the units).
    offset_spacing_s : float
        Goal knots of the offset extracted before the units, if larger than
        ``goal_spacing_s`` (coarse: the waving stays in the residual the units
        learn); 0 extracts it on the final knots.

    ``max_oscillators`` (inherited) is not used: units have free frequencies
    and their number is ``max_units``.
    """

    episodes: int = 16
    iterations: int = 40
    sigma: float = 0.15
    alpha: float = 1.0
    max_step: float = 0.3
    max_units: int = 3
    min_gain: float = 0.05
    ridge: float = 1e-4
    goal_spacing_s: float = 0.2
    offset_spacing_s: float = 0.0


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

    def _fit(self, problem, reporter, rng):
        s: ENACSettings = self.settings
        layout = replace(Layout.from_settings(problem.duration, s), n_osc=1)
        times = problem.times
        moving = [j for j in problem.joints if j.range_deg > 1e-9]
        const = [constant_joint(j.name, float(j.values[j.valid].mean()), layout)
                 for j in problem.joints if j.range_deg <= 1e-9]
        disc = discrete_basis(layout, times)
        coarse = disc
        if s.offset_spacing_s > s.goal_spacing_s:
            # a coarser offset for the units to train against leaves the waving in the residual
            coarse = discrete_basis(replace(layout, goal_times=knots(problem.duration, s.offset_spacing_s)), times)
        offsets = [self._offset(coarse, j.values, j.valid, j.range_deg) for j in moving]
        units: list[list[np.ndarray]] = [[] for _ in moving]  # per joint: theta of each unit
        residual = [j.values - coarse @ c for j, c in zip(moving, offsets)]
        err = np.array([_nrmse(r, j) for r, j in zip(residual, moving)])
        active = [k for k in range(len(moving)) if err[k] > 0]
        for unit in range(s.max_units):
            if not active:
                break
            found = self._train_units(layout, times, [residual[k] for k in active],
                                      [moving[k] for k in active], rng, reporter, unit)
            still = []
            for k, theta in zip(active, found):
                out = self._unit_rollout(layout, theta[None], times)[0]
                new_err = _nrmse(residual[k] - out, moving[k])
                if new_err <= (1.0 - s.min_gain) * err[k]:
                    units[k].append(theta)
                    residual[k] = residual[k] - out
                    err[k] = new_err
                    still.append(k)
            active = still
        joints = []
        for k, j in enumerate(moving):
            osc = sum((self._unit_rollout(layout, u[None], times)[0] for u in units[k]), np.zeros_like(times))
            offsets[k] = self._offset(disc, j.values - osc, j.valid, j.range_deg)  # back-fit the offset
            joints.append((j.name, offsets[k], units[k]))
        return self._motion(layout, joints, const, problem.duration)

    def _offset(self, disc: np.ndarray, values: np.ndarray, valid: np.ndarray, scale: float) -> np.ndarray:
        a = disc[valid]
        y = values[valid] / scale
        coef = np.linalg.solve(a.T @ a + self.settings.ridge * valid.sum() * np.eye(a.shape[1]), a.T @ y)
        return coef * scale

    @staticmethod
    def _unit_rollout(layout: Layout, theta: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Oscillator-only outputs of P units (discrete part held at 0), shape (P, n)."""
        from core.upg.rollout import rollout_joint_batch

        p = theta.shape[0]
        return rollout_joint_batch(0.0, np.zeros(1), np.zeros((p, 1)), layout.b, layout.d, np.exp(theta[:, 0]),
                                   np.ones((p, 1)), theta[:, 1:2], layout.amp_times,
                                   np.abs(theta[:, None, 2:]), layout.a, layout.c, times, layout.dt)

    def _train_units(self, layout: Layout, times: np.ndarray, residuals: list, joints: list,
                     rng: np.random.Generator, reporter, unit: int) -> list[np.ndarray]:
        """One eNAC search per joint for its next unit; returns each joint's best unit theta."""
        s: ENACSettings = self.settings
        searches, scales = [], []
        for r, j in zip(residuals, joints):
            theta0 = _spectral_start(r, j.valid, layout, times)
            scale = np.concatenate([[0.1, 1.0], np.full(layout.n_amp, 0.5 * j.range_deg)])
            searches.append(UnitSearch(theta0 / scale, rng, s))
            scales.append(scale)
        for it in range(s.iterations):
            zs = [srch.ask() for srch in searches]
            theta = np.concatenate([z * sc for z, sc in zip(zs, scales)])
            out = self._unit_rollout(layout, theta, times)
            start = 0
            for srch, r, j in zip(searches, residuals, joints):
                pred = out[start:start + s.episodes]
                start += s.episodes
                e = pred[:, j.valid] - r[j.valid][None, :]
                srch.tell(-100 * np.sqrt(np.mean(e * e, axis=1)) / j.range_deg)
            best = [srch.best_z * sc for srch, sc in zip(searches, scales)]
            reporter(float(np.mean([-srch.best_r for srch in searches])),
                     {j.name: [float(np.exp(b[0]) / (2 * np.pi))] for j, b in zip(joints, best)},
                     {j.name: [float(np.abs(b[2:]).max())] for j, b in zip(joints, best)},
                     stage=f"unit {unit + 1}", rollouts=(it + 1) * s.episodes)
        return [srch.best_z * sc for srch, sc in zip(searches, scales)]

    def _motion(self, layout: Layout, joints, const, duration: float) -> LearnedMotion:
        omegas = [np.exp(u[0]) for _, _, us in joints for u in us]
        amps = [np.abs(u[2:]).max() for _, _, us in joints for u in us]
        omega_clock = float(omegas[int(np.argmax(amps))]) if omegas else 2 * np.pi
        models = []
        for name, coef, us in joints:
            disc = DiscretePart(float(coef[0]), layout.goal_times.copy(), coef[1:].copy(), layout.b, layout.d)
            if us:
                u = np.stack(us)
                rhy = RhythmicPart(np.exp(u[:, 0]) / omega_clock, (u[:, 1] + np.pi) % (2 * np.pi) - np.pi,
                                   layout.amp_times.copy(), np.abs(u[:, 2:]), layout.a, layout.c)
            else:
                rhy = RhythmicPart(np.zeros(0), np.zeros(0), layout.amp_times.copy(),
                                   np.zeros((0, layout.n_amp)), layout.a, layout.c)
            models.append(JointModel(name, disc, rhy))
        motion = LearnedMotion(tuple(models + list(const)), omega_clock, duration, layout.dt)
        motion.meta["coupling"] = _coupling(models)
        return motion


def _nrmse(residual: np.ndarray, joint) -> float:
    v = joint.valid
    return float(100 * np.sqrt(np.mean(residual[v] ** 2)) / joint.range_deg)


def _spectral_start(residual: np.ndarray, valid: np.ndarray, layout: Layout, times: np.ndarray) -> np.ndarray:
    """Unit start ``[log omega, phase, amplitudes]`` from the residual's strongest frequency (0.3-3 Hz)."""
    t, r = times[valid], residual[valid]
    freqs = np.geomspace(0.3, 3.0, 60)
    arg = 2 * np.pi * freqs[:, None] * t[None, :]
    cos_c = (np.cos(arg) * r).mean(axis=1)
    sin_c = (np.sin(arg) * r).mean(axis=1)
    k = int(np.argmax(cos_c ** 2 + sin_c ** 2))
    amp = 2 * np.hypot(cos_c[k], sin_c[k])
    # r ~ amp cos(w t + phase): cos coefficient amp/2 cos(phase), sin coefficient -amp/2 sin(phase)
    phase = float(np.arctan2(-sin_c[k], cos_c[k]))
    return np.concatenate([[np.log(2 * np.pi * freqs[k]), phase], np.full(layout.n_amp, amp)])


def _coupling(models: list[JointModel]) -> list[dict]:
    """Phase offsets theta_ij between units of equal frequency ratio on different joints."""
    out = []
    units = [(m.name, float(r), float(p)) for m in models for r, p in zip(m.rhythmic.freq_ratio, m.rhythmic.phase)]
    for i in range(len(units)):
        for j in range(i + 1, len(units)):
            (ni, ri, pi), (nj, rj, pj) = units[i], units[j]
            if ni != nj and abs(ri - rj) < 1e-2 * max(ri, rj):
                out.append({"from": nj, "to": ni, "freq_ratio": ri,
                            "theta": float((pi - pj + np.pi) % (2 * np.pi) - np.pi)})
    return out
