"""Particle swarm optimisation (global-best, constriction coefficients), ask/tell, whole swarm per batch.

Libraries looked at (PyPI, December 2026): ``pyswarms`` 1.3 has vectorised
swarm evaluation but is unmaintained since 2021 and pins old numpy-era APIs;
``mealpy`` 3.0 and ``niapy`` 2.7 evaluate one solution per call (no batch
objective), ``nevergrad`` 1.0 asks one candidate at a time, ``pymoo`` 0.6 has
batch evaluation and PSO but no ICA or ABC and a much heavier problem API. The
three paper rivals are short, so they are written here against one ask/tell
protocol that lets all joints' populations share a single batched rollout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.optim.base import register_learner
from core.optim.population import PopulationLearner, PopulationSettings


class PSO:
    """Minimiser over ``[0, 1]^dim`` (Clerc-Kennedy constriction: w = 0.7298, c1 = c2 = 1.49618).

    Parameters
    ----------
    dim : int
    rng : numpy Generator
    n : int
        Particles.
    v_max : float
        Velocity clamp per coordinate (box units).
    """

    def __init__(self, dim: int, rng: np.random.Generator, n: int = 30, w: float = 0.7298,
                 c1: float = 1.49618, c2: float = 1.49618, v_max: float = 0.2) -> None:
        self.rng, self.w, self.c1, self.c2, self.v_max = rng, w, c1, c2, v_max
        self.x = rng.random((n, dim))
        self.v = (rng.random((n, dim)) - 0.5) * v_max
        self.p_x = self.x.copy()
        self.p_f = np.full(n, np.inf)
        self.g_x = self.x[0].copy()
        self.g_f = np.inf

    def ask(self) -> np.ndarray:
        return self.x.copy()

    def tell(self, x: np.ndarray, cost: np.ndarray) -> None:
        n = len(cost)
        better = cost < self.p_f[:n]
        self.p_x[:n][better] = x[better]
        self.p_f[:n][better] = cost[better]
        i = int(np.argmin(self.p_f))
        if self.p_f[i] < self.g_f:
            self.g_f, self.g_x = float(self.p_f[i]), self.p_x[i].copy()
        r1 = self.rng.random(self.x.shape)
        r2 = self.rng.random(self.x.shape)
        self.v = self.w * self.v + self.c1 * r1 * (self.p_x - self.x) + self.c2 * r2 * (self.g_x - self.x)
        np.clip(self.v, -self.v_max, self.v_max, out=self.v)
        self.x = np.clip(self.x + self.v, 0.0, 1.0)

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self.g_x, self.g_f


@dataclass
class PSOSettings(PopulationSettings):
    """PSO: constriction coefficients (see :class:`PSO`).

    Attributes
    ----------
    inertia : float
        Share of a particle's velocity kept from one iteration to the next (Clerc-Kennedy: 0.7298).
    c_personal : float
        Pull toward the particle's own best point (acceleration coefficient c1).
    c_global : float
        Pull toward the swarm's best point (acceleration coefficient c2).
    """

    inertia: float = 0.7298
    c_personal: float = 1.49618
    c_global: float = 1.49618


@register_learner
class PSOLearner(PopulationLearner):
    """UPG network trained by particle swarm optimisation."""

    name = "pso"
    Settings = PSOSettings

    def make_optimizer(self, dim: int, rng: np.random.Generator) -> PSO:
        s = self.settings
        return PSO(dim, rng, s.population, s.inertia, s.c_personal, s.c_global)
