"""Black-box population learners (PSO, ICA, ABC, CMA-ES) on the batched UPG rollout.

Each joint's parameter vector (:class:`~core.optim.parametrisation.Layout`) is
searched in the unit box ``[0, 1]^dim``, mapped linearly onto a box taken from
the data: y0 and goals within the joint's range widened by 10 %, the
fundamental within ``[f_min_hz, f_max_hz]`` (log scale), phases in
``[-pi, pi]``, amplitudes in ``[0, 0.6 * range]``. Every optimiser follows one
ask/tell protocol (:class:`AskTell`); per iteration the candidates of all
joints are rolled out together in ONE call of
:func:`core.upg.rollout.rollout_joint_batch`, and the cost of a candidate is
its NRMSE% on the joint's valid samples. The budget (``budget`` rollouts per
joint) is the same setting for every optimiser, so their rows compare.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from core.optim.base import Learner, LearnerSettings
from core.optim.parametrisation import Layout, build_motion, constant_joint, describe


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
    f_min_hz, f_max_hz : float
        Search range of each joint's fundamental.
    """

    budget: int = 2000
    population: int = 30
    f_min_hz: float = 0.3
    f_max_hz: float = 3.0


def joint_box(layout: Layout, values: np.ndarray, valid: np.ndarray, f_min_hz: float,
              f_max_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Search box (lo, hi), each shape (dim,), for one joint (see module docstring)."""
    v = values[valid]
    lo_v, hi_v = float(v.min()), float(v.max())
    r = max(hi_v - lo_v, 1e-6)
    lo = np.empty(layout.dim)
    hi = np.empty(layout.dim)
    lo[0], hi[0] = lo_v - 0.1 * r, hi_v + 0.1 * r
    lo[layout.s_goals], hi[layout.s_goals] = lo_v - 0.1 * r, hi_v + 0.1 * r
    lo[layout.i_logw], hi[layout.i_logw] = np.log(2 * np.pi * f_min_hz), np.log(2 * np.pi * f_max_hz)
    lo[layout.s_phase], hi[layout.s_phase] = -np.pi, np.pi
    lo[layout.s_amp], hi[layout.s_amp] = 0.0, 0.6 * r
    return lo, hi


class PopulationLearner(Learner):
    """Runs one :class:`AskTell` per joint with a shared batched rollout; subclasses make the optimiser."""

    Settings = PopulationSettings

    def make_optimizer(self, dim: int, rng: np.random.Generator) -> AskTell:
        raise NotImplementedError

    def _fit(self, problem, reporter, rng):
        s = self.settings
        layout = Layout.from_settings(problem.duration, s)
        moving = [j for j in problem.joints if j.range_deg > 1e-9]
        const = [constant_joint(j.name, float(j.values[j.valid].mean()), layout)
                 for j in problem.joints if j.range_deg <= 1e-9]
        names = [j.name for j in moving]
        if not moving:
            return build_motion(layout, [], np.zeros((0, layout.dim)), problem.duration, const)
        boxes = [joint_box(layout, j.values, j.valid, s.f_min_hz, s.f_max_hz) for j in moving]
        opts = [self.make_optimizer(layout.dim, rng) for _ in moving]
        used = 0
        while used < s.budget:
            asks = [o.ask() for o in opts]
            n_left = s.budget - used
            asks = [a[:n_left] for a in asks]
            x = np.concatenate([lo + a * (hi - lo) for a, (lo, hi) in zip(asks, boxes)])
            out = layout.rollout(x, problem.times)
            start = 0
            for o, a, j in zip(opts, asks, moving):
                pred = out[start:start + len(a)]
                start += len(a)
                err = pred[:, j.valid] - j.values[j.valid][None, :]
                o.tell(a, 100 * np.sqrt(np.mean(err * err, axis=1)) / j.range_deg)
            used += max(len(a) for a in asks)
            thetas = np.stack([lo + o.best[0] * (hi - lo) for o, (lo, hi) in zip(opts, boxes)])
            reporter(float(np.mean([o.best[1] for o in opts])), *describe(layout, names, thetas),
                     stage=self.name, rollouts=used)
        thetas = np.stack([lo + o.best[0] * (hi - lo) for o, (lo, hi) in zip(opts, boxes)])
        return build_motion(layout, names, thetas, problem.duration, const)
