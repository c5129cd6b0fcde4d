"""Black-box population learners (PSO, ICA, ABC, CMA-ES) on the batched UPG rollout.

The structure (one clock, the loop, the goal-change times and ramps) is the
one every learner shares (:func:`core.optim.compact.find_structure`). Each
joint's numbers inside it (:class:`~core.optim.compact_layout.CompactLayout`:
y0, goals, a phase and an amplitude per harmonic) are searched in the unit box
``[0, 1]^dim``, mapped linearly onto a box taken from the data: y0 and goals
within the joint's range widened by 10 %, phases in ``[-pi, pi]``,
amplitudes in ``[0, 0.6 * range]``. Every optimiser follows one
ask/tell protocol (:class:`AskTell`); per iteration the candidates of all
joints are rolled out together in ONE call of
:func:`core.upg.rollout.rollout_joint_batch`, and the cost of a candidate is
its NRMSE% on the joint's valid samples. The budget (``budget`` rollouts per
joint) is the same setting for every optimiser, so their rows compare. As
for the fast learner and eNAC, a joint whose found oscillators fit a posture
change inside the loop leaves it and gets goal changes of its own
(:func:`core.optim.compact_fit.joints_out_of_loop`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from core.optim.base import Learner, LearnerSettings
from core.optim.compact import find_structure
from core.optim.compact_fit import build_compact_motion, joints_out_of_loop, oscillators_carry_posture
from core.optim.compact_layout import CompactLayout
from core.optim.metrics import oscillator_part
from core.optim.structure import loop_envelope


class AskTell(Protocol):
    """One minimiser over the unit box ``[0, 1]^dim``."""

    def ask(self) -> np.ndarray:
        """Candidates to evaluate next, shape (n, dim), inside the box."""

    def tell(self, x: np.ndarray, cost: np.ndarray) -> None:
        """Costs of the candidates of the last :meth:`ask`, shape (n,)."""

    @property
    def best(self) -> tuple[np.ndarray, float]:
        """Best point seen (dim,) and its cost."""


@dataclass
class PopulationSettings(LearnerSettings):
    """Settings shared by the black-box learners.

    Attributes
    ----------
    budget : int
        Rollouts per joint (the same for PSO, ICA, ABC and CMA-ES).
    population : int
        Candidates per iteration.
    """

    budget: int = 2000
    population: int = 30


class PopulationLearner(Learner):
    """Runs one :class:`AskTell` per joint with a shared batched rollout; subclasses make the optimiser."""

    Settings = PopulationSettings

    def make_optimizer(self, dim: int, rng: np.random.Generator) -> AskTell:
        raise NotImplementedError

    def _fit(self, problem, reporter, rng, st=None):
        s = self.settings
        st = find_structure(problem, s) if st is None else st
        lay = CompactLayout(st, s.d, s.a, s.c, s.dt)
        moving = [j for j in problem.joints if j.range_deg > 1e-9]
        const = [(j.name, float(j.values[j.valid].mean())) for j in problem.joints if j.range_deg <= 1e-9]
        names = [j.name for j in moving]
        if not moving:
            return lay.motion([], np.zeros((0, lay.dim)), problem.duration, s, const)
        boxes = [lay.box(j.values, j.valid) for j in moving]
        opts = [self.make_optimizer(lay.dim, rng) for _ in moving]
        used = 0
        while used < s.budget:
            asks = [o.ask() for o in opts]
            n_left = s.budget - used
            asks = [a[:n_left] for a in asks]
            x = np.concatenate([lo + a * (hi - lo) for a, (lo, hi) in zip(asks, boxes)])
            out = lay.rollout(x, problem.times)
            start = 0
            for o, a, j in zip(opts, asks, moving):
                pred = out[start:start + len(a)]
                start += len(a)
                err = pred[:, j.valid] - j.values[j.valid][None, :]
                o.tell(a, 100 * np.sqrt(np.mean(err * err, axis=1)) / j.range_deg)
            used += max(len(a) for a in asks)
            thetas = np.stack([lo + o.best[0] * (hi - lo) for o, (lo, hi) in zip(opts, boxes)])
            reporter(float(np.mean([o.best[1] for o in opts])), *lay.describe(names, thetas),
                     stage=self.name, rollouts=used)
        thetas = np.stack([lo + o.best[0] * (hi - lo) for o, (lo, hi) in zip(opts, boxes)])
        fits = [lay.joint_fit(n, th, o.best[1]) for n, th, o in zip(names, thetas, opts)]
        if st.has_loop:
            # the same rule as the fast learner and eNAC: oscillators that fit a posture change
            # leave the loop (they would swing the joint for as long as it is held), and the joint
            # gets goal changes of its own
            motion = build_compact_motion(st, fits, problem.duration, s, const)
            osc = oscillator_part(motion, problem.times)
            inside = loop_envelope(problem.times, st.loop_start, st.loop_end, s.a, s.c) > 0.5
            for k, (j, f) in enumerate(zip(moving, fits)):
                col = motion.joint_names.index(j.name)
                if f.harmonics.size and oscillators_carry_posture(j, problem.times, osc[:, col], inside, st.omega):
                    theta = thetas[k].copy()
                    theta[lay.s_amp] = 0.0
                    fits[k] = lay.joint_fit(j.name, theta, f.nrmse)
                    fits[k].posture_in_loop = True
            if not any(f.harmonics.size for f, j in zip(fits, moving) if j.scored):
                # no scored joint keeps an oscillator: no loop, goals free to change anywhere
                return self._fit(problem, reporter, rng, find_structure(problem, s, allow_loop=False))
        return build_compact_motion(st, joints_out_of_loop(problem, s, st, fits), problem.duration, s, const)
