"""The fast learner: linear least squares through the UPG's exact linear responses.

For fixed frequency and phases the rollout is linear in everything else
(:class:`core.optim.linear.LinearSolver`). By default (``rhythm_first``) the
oscillators are fitted to the rhythm and the goals to the rest, per joint:

1. **wave**: the zero-phase band-pass of the joint (``rhythm_band_*_hz``,
   :func:`core.optim.metrics.bandpass`), over its range;
2. **frequency**: on a log grid (``f_min_hz`` .. ``f_max_hz``, ``n_freq``
   points, the band a person waves in) a ridge fit of the wave by the
   fundamental alone at constant amplitude plus a cubic trend; the frequency
   explaining the most band-passed variance wins, refined by a parabola
   through its neighbours (log scale). Joints with one valid mask share the solves;
3. **phases** from a free cos/sin solve of every harmonic at that frequency
   (:func:`~core.optim.linear.phase_from_free`), then ``refine_iterations``
   damped Gauss-Newton steps over (log omega, phases) against the wave, the
   knot amplitudes projected out (variable projection), each kept only if it
   lowers the error (scored joints only: range >= ``min_range_deg``);
   amplitudes >= 0 fitted to the wave;
4. **final solve** on the data: goals free, amplitudes >= 0 held near the
   wave's by ``amplitude_prior`` (negative ones dropped and re-solved;
   ``scipy.optimize.lsq_linear`` if that does not settle in 4 passes).

With ``rhythm_first=False`` steps 1-3 are instead the joint search: goals
and free-phase (per amplitude knot) oscillators fitted together to the raw
data for every grid frequency, optionally with coarser goals
(``search_goal_spacing_s``), then refined on the data and solved with
amplitudes >= 0 (held near the coarse search's when goals were coarse).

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

from core.optim.base import Learner, LearnerSettings, register_learner
from core.optim.linear import LinearSolver, phase_from_free
from core.optim.metrics import bandpass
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
        Joint search only: goal knot spacing during the frequency and phase
        search, if larger than ``goal_spacing_s`` (0: the dense goals).
    goal_spacing_s : float
        Denser goal knots than the default: the goals follow the clips'
        non-periodic detail, so the oscillators are left the wave.
    goal_smoothness : float
        Ridge on the goals' second differences, relative to the number of
        samples (range-scaled); 0 by default (it cost accuracy on the MSR clips).
    rhythm_first : bool
        Fit the oscillators to the band-passed wave first (default), or use the joint search.
    rhythm_band_low_hz, rhythm_band_high_hz : float
        The band of the wave.
    amplitude_prior : float
        Weight (relative to the number of samples, range-scaled) holding the
        final solve's amplitudes near the wave's (or the coarse search's).
    """

    goal_spacing_s: float = 0.1
    f_min_hz: float = 0.5
    f_max_hz: float = 2.5
    n_freq: int = 30
    ridge: float = 1e-4
    refine_iterations: int = 2
    search_goal_spacing_s: float = 0.0
    goal_smoothness: float = 0.0
    rhythm_first: bool = True
    rhythm_band_low_hz: float = 0.5
    rhythm_band_high_hz: float = 3.0
    amplitude_prior: float = 0.01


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
        solver = LinearSolver(layout, times, s.ridge, s.goal_smoothness)
        omegas = 2 * np.pi * np.geomspace(s.f_min_hz, s.f_max_hz, s.n_freq)
        thetas = np.empty((len(moving), layout.dim))
        loss = np.empty(len(moving))
        # optionally search frequency and phases with coarser goals (they then cannot follow the wave)
        coarse = solver
        if s.search_goal_spacing_s > s.goal_spacing_s:
            coarse = LinearSolver(replace(layout, goal_times=knots(problem.duration, s.search_goal_spacing_s)),
                                  times, s.ridge, s.goal_smoothness)
        waves = None
        if s.rhythm_first and layout.n_osc:
            waves = self._waves(problem, moving)
            starts = self._grid_starts(solver, moving, omegas, waves)
        else:
            starts = self._grid_starts(coarse, moving, omegas) if layout.n_osc else [None] * len(moving)
        for k, j in enumerate(moving):
            if waves is not None:
                omega, phase, amps = self._wave_fit(solver, j, waves[k], starts[k])
                thetas[k] = solver.refit_with_prior(j.values, j.valid, j.range_deg, omega, phase, amps,
                                                    s.amplitude_prior)
            else:
                thetas[k] = self._fit_joint(coarse, solver, j, starts[k])
            loss[k] = _nrmse(solver, thetas[k], j)
            # one report per joint: a cancel stops before the next joint
            done = [m.name for m in moving[:k + 1]]
            reporter(float(np.mean(loss[:k + 1])), *describe(layout, done, thetas[:k + 1]), stage=f"joint {j.name}")
        names = [j.name for j in moving]
        return build_motion(layout, names, thetas, problem.duration, const)

    @staticmethod
    def _grid_starts(solver: "LinearSolver", joints, omegas: np.ndarray,
                     waves: list[np.ndarray] | None = None) -> list[np.ndarray]:
        """Step 1-2 for every joint: ``p = [log omega, phases]``; joints with one valid mask share the solves.

        With ``waves`` (each joint's scaled band-passed samples) only the
        oscillators are fitted, to the wave; otherwise goals and oscillators to the data.
        """
        layout = solver.layout
        groups: dict[bytes, list[int]] = {}
        for k, j in enumerate(joints):
            groups.setdefault(j.valid.tobytes(), []).append(k)
        starts: list[np.ndarray] = [np.zeros(0)] * len(joints)
        k1, ka = (0, 1) if waves is not None else (solver.disc.shape[1], layout.n_amp)
        solve = solver.free_phase if waves is None else solver.rhythm_free_phase
        for members in groups.values():
            valid = joints[members[0]].valid
            if waves is None:
                y = np.column_stack([joints[k].values[valid] / joints[k].range_deg for k in members])
            else:
                y = np.column_stack([waves[k] for k in members])
            if waves is None:
                _, sse = solve(y, valid, omegas)
            else:
                # the fundamental alone picks the frequency: with every harmonic a subharmonic
                # (its 2nd harmonic on the wave) would fit as well and win as often
                _, sse = solve(y, valid, omegas, 1)
            for g, k in enumerate(members):
                omega = _parabola_min(np.log(omegas), sse[:, g], int(np.argmin(sse[:, g])))
                coef, _ = solve(y[:, g:g + 1], valid, np.array([omega]))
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
        p = self._refine(coarse, j, start)
        omega, phase = float(np.exp(p[0])), p[1:]
        if coarse is not solver and s.amplitude_prior > 0:
            theta_coarse = coarse.bounded(j.values, j.valid, j.range_deg, omega, phase)[0]
            amps = theta_coarse[coarse.layout.s_amp] / j.range_deg
            return solver.refit_with_prior(j.values, j.valid, j.range_deg, omega, phase, amps, s.amplitude_prior)
        return solver.bounded(j.values, j.valid, j.range_deg, omega, phase)[0]

    def _waves(self, problem, moving) -> list[np.ndarray]:
        """Each joint's wave: its band-passed valid samples over its range, shape (n_valid,) each."""
        s: FastSettings = self.settings
        band = (s.rhythm_band_low_hz, s.rhythm_band_high_hz)
        valid = np.column_stack([j.valid for j in moving])
        waves = bandpass(np.column_stack([j.values for j in moving]), problem.times, valid, band)  # one call
        return [waves[j.valid, k] / j.range_deg for k, j in enumerate(moving)]

    def _refine(self, solver: "LinearSolver", j, start: np.ndarray) -> np.ndarray:
        """Step 3: Gauss-Newton steps over p = (log omega, phases) on the joint's data, each kept if it helps."""
        p = start
        sse = _sse(solver, p, j)
        for _ in range(self.settings.refine_iterations):
            cand = _gauss_newton_step(
                lambda q: solver.ridge_residual(j.values, j.valid, j.range_deg, float(np.exp(q[0])), q[1:]), p)
            cand_sse = _sse(solver, cand, j)
            if cand_sse >= sse:
                break
            p, sse = cand, cand_sse
        return p

    def _wave_fit(self, solver: "LinearSolver", j, wave: np.ndarray, start: np.ndarray):
        """Gauss-Newton refinement of (log omega, phases) on the scaled wave; returns (omega, phases, amplitudes)."""

        def residual(p: np.ndarray) -> np.ndarray:
            return solver.rhythm_residual(wave, j.valid, float(np.exp(p[0])), p[1:])

        p = start
        r = residual(p)
        sse = float(r @ r)
        # joints that are not scored (they move less) keep the grid's estimate: it saves half the time
        iterations = self.settings.refine_iterations if j.range_deg >= self.settings.min_range_deg else 0
        for _ in range(iterations):
            cand = _gauss_newton_step(residual, p)
            r = residual(cand)
            if float(r @ r) >= sse:
                break
            p, sse = cand, float(r @ r)
        omega, phase = float(np.exp(p[0])), p[1:]
        return omega, phase, solver.wave_amplitudes(wave, j.valid, omega, phase)


def _sse(solver: LinearSolver, p: np.ndarray, joint) -> float:
    r = solver.ridge_residual(joint.values, joint.valid, joint.range_deg, float(np.exp(p[0])), p[1:])
    return float(r @ r)


def _nrmse(solver: LinearSolver, theta: np.ndarray, joint) -> float:
    """NRMSE% of theta's response on the joint's valid samples (the linear model equals the rollout)."""
    pred = solver.predict(theta)
    v = joint.valid
    return float(100 * np.sqrt(np.mean((pred[v] - joint.values[v]) ** 2)) / joint.range_deg)


def _gauss_newton_step(residual, p0: np.ndarray) -> np.ndarray:
    """One damped Gauss-Newton step over p = (log omega, phases), linear part projected out.

    ``residual(p)`` is that of the ridge solve with p fixed (variable
    projection); its Jacobian is taken by forward differences.
    """
    eps = 1e-5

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
