"""Parameter vectors of the compact structure, for the learners that search by rollouts (eNAC, PSO, ICA, ABC, CMA-ES).

Inside a :class:`~core.optim.structure.Structure` (clock, loop, goal-change
times and ramps, all shared) one joint's numbers are::

    theta = [ y0, goals[0..K-1], phase[0..H-1], amplitude[0..H-1] ]

oscillator ``h`` running at ``h + 1`` times the clock with amplitude
``|amplitude[h]|`` inside the loop and 0 outside it. Every candidate of a
population (of every joint) is rolled out in one call of
:func:`core.upg.rollout.rollout_joint_batch`, the same integration the player
and the metrics use. The motion is built by :func:`~core.optim.compact_fit.build_compact_motion`,
as for the fast learner: every learner produces the same structure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.optim.compact_fit import JointFit, build_compact_motion
from core.optim.structure import Structure
from core.upg.model import LearnedMotion


@dataclass
class CompactLayout:
    """The structure and the constants a population rolls out with.

    Attributes
    ----------
    structure : Structure
    d, a, c, dt : float
        Soft-start rate, Hopf gains and the integration step.
    """

    structure: Structure
    d: float
    a: float
    c: float
    dt: float

    @property
    def n_goals(self) -> int:
        return int(self.structure.goal_times.size)

    @property
    def n_osc(self) -> int:
        return int(self.structure.harmonics)

    @property
    def dim(self) -> int:
        return 1 + self.n_goals + 2 * self.n_osc

    @property
    def s_goals(self) -> slice:
        return slice(1, 1 + self.n_goals)

    @property
    def s_phase(self) -> slice:
        return slice(1 + self.n_goals, 1 + self.n_goals + self.n_osc)

    @property
    def s_amp(self) -> slice:
        return slice(1 + self.n_goals + self.n_osc, self.dim)

    def amp_schedule(self) -> tuple[np.ndarray, np.ndarray]:
        """``(amp_times, on)``: knot times (s) and 1 inside the loop, 0 outside, shapes (Ka,)."""
        st = self.structure
        if not st.has_loop:
            return np.zeros(1), np.zeros(1)
        times = [0.0] if st.loop_start <= 0 else [0.0, st.loop_start]
        if st.loop_end is not None:
            times.append(st.loop_end)
        on = np.zeros(len(times))
        on[0 if st.loop_start <= 0 else 1] = 1.0
        return np.asarray(times), on

    def rollout(self, theta: np.ndarray, times: np.ndarray, b: float | np.ndarray | None = None) -> np.ndarray:
        """Outputs (degrees) of P parameter vectors at ``times``.

        Parameters
        ----------
        theta : ndarray, shape (P, dim)
        times : ndarray, shape (n,)
        b : float or ndarray (P,), optional
            Discrete stiffness; default the structure's.

        Returns
        -------
        ndarray, shape (P, n)
        """
        from core.upg.rollout import rollout_joint_batch

        theta = np.atleast_2d(theta)
        p = theta.shape[0]
        st = self.structure
        amp_times, on = self.amp_schedule()
        h = max(self.n_osc, 0)
        ratio = np.broadcast_to(np.arange(1, h + 1, dtype=np.float64), (p, h))
        amps = np.abs(theta[:, self.s_amp])[:, :, None] * on[None, None, :]
        y0 = theta[:, 0]
        # the UPG is shift-invariant: roll out from 0 and add y0 (members with different y0 share one call)
        out = rollout_joint_batch(0.0, st.goal_times, theta[:, self.s_goals] - y0[:, None],
                                  st.b if b is None else b, self.d, st.omega, np.ascontiguousarray(ratio),
                                  np.ascontiguousarray(theta[:, self.s_phase]), amp_times, np.ascontiguousarray(amps),
                                  self.a, self.c, times, self.dt, ramps=st.ramps)
        return np.asarray(out) + y0[:, None]

    def joint_fit(self, name: str, theta: np.ndarray, nrmse: float = float("nan"), b: float | None = None) -> JointFit:
        """One joint's numbers as a :class:`JointFit` (harmonics with amplitude 0 are dropped)."""
        amps = np.abs(theta[self.s_amp])
        keep = amps > 1e-9
        harmonics = np.arange(1, self.n_osc + 1)[keep]
        return JointFit(name, float(theta[0]), theta[self.s_goals].copy(), harmonics, amps[keep],
                        theta[self.s_phase][keep].copy(), nrmse, self.structure.b if b is None else float(b))

    def motion(self, names: list[str], thetas: np.ndarray, duration: float, settings,
               constant: list[tuple[str, float]] = (), nrmse: list[float] | None = None,
               stiffness: list[float] | None = None) -> LearnedMotion:
        """The LearnedMotion of the joints' parameter vectors (same model as the fast learner's).

        ``stiffness``: each joint's discrete stiffness (default the structure's for all).
        """
        fits = [self.joint_fit(n, th, float("nan") if nrmse is None else nrmse[k],
                               None if stiffness is None else stiffness[k])
                for k, (n, th) in enumerate(zip(names, np.atleast_2d(thetas)))]
        return build_compact_motion(self.structure, fits, duration, settings, constant)

    def box(self, values: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Search box (lo, hi), each shape (dim,): y0 and goals within the range widened by a tenth,
        phases in [-pi, pi], amplitudes in [0, 0.6 * range]."""
        v = values[valid]
        lo_v, hi_v = float(v.min()), float(v.max())
        r = max(hi_v - lo_v, 1e-6)
        lo, hi = np.empty(self.dim), np.empty(self.dim)
        lo[0], hi[0] = lo_v - 0.1 * r, hi_v + 0.1 * r
        lo[self.s_goals], hi[self.s_goals] = lo_v - 0.1 * r, hi_v + 0.1 * r
        lo[self.s_phase], hi[self.s_phase] = -np.pi, np.pi
        lo[self.s_amp], hi[self.s_amp] = 0.0, 0.6 * r
        return lo, hi

    def describe(self, names: list[str], thetas: np.ndarray) -> tuple[dict, dict]:
        """Per-joint oscillator frequencies (Hz) and amplitudes (deg), for progress reports."""
        hz = np.arange(1, self.n_osc + 1) * self.structure.omega / (2 * np.pi)
        thetas = np.atleast_2d(thetas)
        return ({n: hz.tolist() for n in names},
                {n: np.abs(th[self.s_amp]).tolist() for n, th in zip(names, thetas)})
