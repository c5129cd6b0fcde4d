"""The fast learner: linear least squares through the UPG's exact linear responses.

For fixed frequency and phases the rollout is linear in everything else
(``core.optim.linear``), so per joint:

1. **frequency, free phase**: for each frequency on a log grid
   (``f_min_hz`` .. ``f_max_hz``, ``n_freq`` points) solve one ridge
   least-squares problem for ``[y0, goals, a_hk, b_hk]``: the discrete basis
   plus amplitude-schedule-weighted ``cos/sin(h w t)`` columns. Joints with
   the same valid samples share the design. The best frequency is refined by
   a parabola through its neighbours (log scale);
2. **phases**: each harmonic's phase is the principal direction of its knot
   coefficients (:func:`~core.optim.linear.phase_from_free`);
3. **refine**: ``refine_iterations`` damped Gauss-Newton steps over
   (log omega, phases), the linear part projected out (variable projection),
   each kept only if it lowers the error;
4. **final solve** with frequency and phases fixed: goals free, amplitudes
   >= 0 (negative ones dropped and re-solved; ``scipy.optimize.lsq_linear``
   if that does not settle in 4 passes).

Steps 1-3 may use a coarser goal schedule (``search_goal_spacing_s``) than
the returned motion; by default they use the same one.

The linear model is the rollout, not an approximation of it: the discrete
columns are rollouts of unit goals and the rhythmic columns use the same
closed-form radius response as :mod:`core.upg.rollout` (a test checks that the
two agree), so the refinement needs no further rollouts.

Every residual is computed on the joint's valid samples only. Nothing is
random: the seed is only recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import lsq_linear

from core.optim.base import Learner, LearnerSettings, register_learner
from core.optim.linear import amplitude_basis, discrete_basis, fixed_phase_columns, phase_from_free, ridge_solve_batch
from core.optim.parametrisation import Layout, build_motion, constant_joint, describe, knots


@dataclass
class FastSettings(LearnerSettings):
    """Fast learner settings (model structure from :class:`LearnerSettings`).

    Attributes
    ----------
    f_min_hz, f_max_hz : float
        Frequency search range of the fundamental.
    n_freq : int
        Log-spaced grid points in that range.
    ridge : float
        Ridge penalty per column, relative to the number of samples (data scaled by range).
    refine_iterations : int
        Gauss-Newton steps over (omega, phases).
    search_goal_spacing_s : float
        Goal knot spacing during the frequency and phase search, if larger
        than ``goal_spacing_s`` (coarse goals leave the waving to the
        oscillators; on the MSR clips this costs accuracy, so the default 0
        searches with the dense goals).
    goal_spacing_s : float
        Denser goal knots than the default: the offset carries most of these clips' motion.
    """

    goal_spacing_s: float = 0.15
    f_min_hz: float = 0.3
    f_max_hz: float = 3.0
    n_freq: int = 30
    ridge: float = 1e-4
    refine_iterations: int = 2
    search_goal_spacing_s: float = 0.0


class LinearSolver:
    """Per-clip linear bases, solving the linear part of one joint for given (omega, phases)."""

    def __init__(self, layout: Layout, times: np.ndarray, ridge: float) -> None:
        self.layout = layout
        self.times = times
        self.disc = discrete_basis(layout, times)  # (n, K+1)
        self.amp = amplitude_basis(layout, times)  # (n, Ka)
        self.ridge = ridge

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
        from core.optim.linear import rhythmic_columns

        n_osc = self.layout.n_osc
        t = self.times[valid]
        rhy = rhythmic_columns(self.amp[valid], t, omegas, n_osc)
        d = np.broadcast_to(self.disc[valid], (len(omegas),) + self.disc[valid].shape)
        a = np.concatenate([d, rhy], axis=2)
        pen = np.full(a.shape[2], self.ridge * valid.sum())
        return ridge_solve_batch(a, values, pen)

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
        coef = np.linalg.solve(a.T @ a + self.ridge * valid.sum() * np.eye(a.shape[1]), a.T @ y)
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
        n_lin = a.shape[1]
        lam = np.sqrt(self.ridge * valid.sum())
        k1 = self.disc.shape[1]
        ata, aty = a.T @ a + lam * lam * np.eye(n_lin), a.T @ y
        free = np.ones(n_lin, dtype=bool)
        coef = np.zeros(n_lin)
        # amplitudes >= 0: drop the negative ones and re-solve (a few passes settle it);
        # the exact bounded solver is the fallback if they do not
        for _ in range(4):
            coef[:] = 0.0
            coef[free] = np.linalg.solve(ata[np.ix_(free, free)], aty[free])
            negative = coef[k1:] < 0
            if not negative.any():
                break
            free[k1:] &= ~negative
        else:
            lower = np.full(n_lin, -np.inf)
            lower[k1:] = 0.0
            a_aug = np.vstack([a, lam * np.eye(n_lin)])
            y_aug = np.concatenate([y, np.zeros(n_lin)])
            coef = lsq_linear(a_aug, y_aug, bounds=(lower, np.inf), method="bvls").x
        x = coef * scale
        res = a @ coef - y
        theta = lay.pack(x[0], x[1:k1], omega, phase, x[k1:].reshape(lay.n_osc, lay.n_amp))
        return theta, float(res @ res)


@register_learner
class FastLearner(Learner):
    """Least-squares learner (see module docstring)."""

    name = "fast"
    Settings = FastSettings

    def _fit(self, problem, reporter, rng):
        s: FastSettings = self.settings
        layout = Layout.from_settings(problem.duration, s)
        times = problem.times
        moving = [j for j in problem.joints if j.range_deg > 1e-9]
        const = [constant_joint(j.name, float(j.values[j.valid].mean()), layout)
                 for j in problem.joints if j.range_deg <= 1e-9]
        if not moving:
            return build_motion(layout, [], np.zeros((0, layout.dim)), problem.duration, const)
        solver = LinearSolver(layout, times, s.ridge)
        omegas = 2 * np.pi * np.geomspace(s.f_min_hz, s.f_max_hz, s.n_freq)
        thetas = np.empty((len(moving), layout.dim))
        loss = np.empty(len(moving))
        # optionally search frequency and phases with coarser goals (they then cannot follow the wave)
        coarse = solver
        if s.search_goal_spacing_s > s.goal_spacing_s:
            coarse = LinearSolver(replace(layout, goal_times=knots(problem.duration, s.search_goal_spacing_s)),
                                  times, s.ridge)
        starts = self._grid_starts(coarse, moving, omegas) if layout.n_osc else [None] * len(moving)
        for k, j in enumerate(moving):
            thetas[k] = self._fit_joint(coarse, solver, j, starts[k])
            loss[k] = _nrmse(solver, thetas[k], j)
            # one report per joint: a cancel stops before the next joint
            done = [m.name for m in moving[:k + 1]]
            reporter(float(np.mean(loss[:k + 1])), *describe(layout, done, thetas[:k + 1]), stage=f"joint {j.name}")
        names = [j.name for j in moving]
        return build_motion(layout, names, thetas, problem.duration, const)

    @staticmethod
    def _grid_starts(solver: "LinearSolver", joints, omegas: np.ndarray) -> list[np.ndarray]:
        """Step 1-2 for every joint: ``p = [log omega, phases]``; joints with one valid mask share the solves."""
        layout = solver.layout
        groups: dict[bytes, list[int]] = {}
        for k, j in enumerate(joints):
            groups.setdefault(j.valid.tobytes(), []).append(k)
        starts: list[np.ndarray] = [np.zeros(0)] * len(joints)
        k1, ka = solver.disc.shape[1], layout.n_amp
        for members in groups.values():
            valid = joints[members[0]].valid
            y = np.column_stack([joints[k].values[valid] / joints[k].range_deg for k in members])
            _, sse = solver.free_phase(y, valid, omegas)
            for g, k in enumerate(members):
                omega = _parabola_min(np.log(omegas), sse[:, g], int(np.argmin(sse[:, g])))
                coef, _ = solver.free_phase(y[:, g:g + 1], valid, np.array([omega]))
                phase = np.empty(layout.n_osc)
                for h in range(layout.n_osc):
                    base = k1 + 2 * h * ka
                    phase[h], _ = phase_from_free(coef[0, base:base + ka, 0], coef[0, base + ka:base + 2 * ka, 0])
                starts[k] = np.concatenate([[np.log(omega)], phase])
        return starts

    def _fit_joint(self, coarse: "LinearSolver", solver: "LinearSolver", j, start: np.ndarray | None) -> np.ndarray:
        """Steps 3-4 of the module docstring for one joint; returns theta, shape (dim,).

        Frequency and phases are refined against the search goal schedule
        (``coarse``), the final linear solve uses the motion's (``solver``).
        """
        s: FastSettings = self.settings
        if start is None:
            return solver.bounded(j.values, j.valid, j.range_deg, 2 * np.pi, np.zeros(0))[0]
        p = start
        sse = _sse(coarse, p, j)
        for _ in range(s.refine_iterations):
            cand = _gauss_newton_step(coarse, p, j)
            cand_sse = _sse(coarse, cand, j)
            if cand_sse >= sse:
                break
            p, sse = cand, cand_sse
        return solver.bounded(j.values, j.valid, j.range_deg, float(np.exp(p[0])), p[1:])[0]


def _sse(solver: LinearSolver, p: np.ndarray, joint) -> float:
    r = solver.ridge_residual(joint.values, joint.valid, joint.range_deg, float(np.exp(p[0])), p[1:])
    return float(r @ r)


def _nrmse(solver: LinearSolver, theta: np.ndarray, joint) -> float:
    """NRMSE% of theta's response on the joint's valid samples (the linear model equals the rollout)."""
    pred = solver.predict(theta)
    v = joint.valid
    return float(100 * np.sqrt(np.mean((pred[v] - joint.values[v]) ** 2)) / joint.range_deg)


def _gauss_newton_step(solver: LinearSolver, p0: np.ndarray, joint) -> np.ndarray:
    """One damped Gauss-Newton step over p = (log omega, phases), linear part projected out.

    The residual ``r(p)`` is that of the ridge solve with p fixed (variable
    projection); its Jacobian is taken by forward differences.
    """
    eps = 1e-5

    def residual(p: np.ndarray) -> np.ndarray:
        return solver.ridge_residual(joint.values, joint.valid, joint.range_deg, float(np.exp(p[0])), p[1:])

    r0 = residual(p0)
    jac = np.empty((r0.size, p0.size))
    for q in range(p0.size):
        dp = p0.copy()
        dp[q] += eps
        jac[:, q] = (residual(dp) - r0) / eps
    jtj = jac.T @ jac
    damp = 1e-3 * np.trace(jtj) / p0.size + 1e-12
    step = -np.linalg.solve(jtj + damp * np.eye(p0.size), jac.T @ r0)
    step[0] = np.clip(step[0], -0.2, 0.2)
    step[1:] = np.clip(step[1:], -0.5, 0.5)
    return p0 + step


def _parabola_min(x: np.ndarray, y: np.ndarray, i: int) -> float:
    """exp of the vertex of the parabola through the grid minimum and its neighbours (log-omega grid)."""
    if i == 0 or i == len(x) - 1:
        return float(np.exp(x[i]))
    x0, x1, x2 = x[i - 1:i + 2]
    y0, y1, y2 = y[i - 1:i + 2]
    den = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
    b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
    if a <= 0:
        return float(np.exp(x1))
    return float(np.exp(np.clip(-b / (2 * a), x0, x2)))
