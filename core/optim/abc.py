"""Artificial bee colony (Karaboga 2005; the paper's "honey bee" optimiser), ask/tell, one batch per cycle.

Why hand-written: see :mod:`core.optim.pso`.

``n_sources = population // 2`` food sources. One cycle asks, in one batch,
every employed bee's candidate ``v = x_i + phi (x_i - x_k)`` (one random
coordinate, ``phi ~ U(-1, 1)``, k a random other source), every onlooker's
candidate around a source chosen with probability proportional to fitness
``1 / (1 + cost)``, and a random point for each source abandoned after
``limit`` failed trials (scouts). Deviation from the sequential textbook
order: the onlookers choose their sources from the fitness *before* this
cycle's employed phase, so that the whole cycle is one batch; selection is
then greedy per source, in employed-then-onlooker order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.optim.base import register_learner
from core.optim.population import PopulationLearner, PopulationSettings


class ABC:
    """Minimiser over ``[0, 1]^dim``."""

    def __init__(self, dim: int, rng: np.random.Generator, n: int = 30, limit: int | None = None) -> None:
        self.rng, self.dim = rng, dim
        self.ns = max(2, n // 2)
        self.limit = limit if limit is not None else self.ns * dim // 2
        self.x = rng.random((self.ns, dim))
        self.f = np.full(self.ns, np.inf)
        self.trials = np.zeros(self.ns, dtype=int)
        self.started = False
        self.target = np.arange(self.ns)
        self.n_scouts = 0
        self.best_x, self.best_f = self.x[0].copy(), np.inf

    def _neighbour(self, i: np.ndarray) -> np.ndarray:
        k = (i + self.rng.integers(1, self.ns, size=len(i))) % self.ns
        j = self.rng.integers(0, self.dim, size=len(i))
        v = self.x[i].copy()
        phi = self.rng.uniform(-1.0, 1.0, size=len(i))
        v[np.arange(len(i)), j] += phi * (self.x[i, j] - self.x[k, j])
        return np.clip(v, 0.0, 1.0)

    def ask(self) -> np.ndarray:
        if not self.started:
            return self.x.copy()
        fit = 1.0 / (1.0 + self.f)
        onlook = self.rng.choice(self.ns, size=self.ns, p=fit / fit.sum())
        scouts = np.flatnonzero(self.trials > self.limit)
        self.target = np.concatenate([np.arange(self.ns), onlook, scouts])
        cand = np.vstack([self._neighbour(np.arange(self.ns)), self._neighbour(onlook),
                          self.rng.random((len(scouts), self.dim))])
        self.n_scouts = len(scouts)
        return cand

    def tell(self, x: np.ndarray, cost: np.ndarray) -> None:
        n = len(cost)
        if not self.started:
            self.x[:n], self.f[:n] = x, cost
            self.started = True
            k = int(np.argmin(self.f))
            self.best_x, self.best_f = self.x[k].copy(), float(self.f[k])
            return
        n_greedy = len(self.target) - self.n_scouts
        for q in range(min(n, n_greedy)):
            i = self.target[q]
            if cost[q] < self.f[i]:
                self.x[i], self.f[i], self.trials[i] = x[q], cost[q], 0
            else:
                self.trials[i] += 1
        for q in range(n_greedy, n):
            i = self.target[q]  # scout: the abandoned source is replaced whatever its cost
            self.x[i], self.f[i], self.trials[i] = x[q], cost[q], 0
        k = int(np.argmin(self.f))
        if self.f[k] < self.best_f:
            self.best_x, self.best_f = self.x[k].copy(), float(self.f[k])

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self.best_x, self.best_f


@dataclass
class ABCSettings(PopulationSettings):
    """ABC: the abandonment limit.

    Attributes
    ----------
    limit : int
        Failed trials before a food source is abandoned (0: n_sources * dim / 2).
    """

    limit: int = 0


@register_learner
class ABCLearner(PopulationLearner):
    """UPG network trained by the artificial bee colony (the paper's "UPGNN + HBO")."""

    name = "abc"
    Settings = ABCSettings

    def make_optimizer(self, dim: int, rng: np.random.Generator) -> ABC:
        s = self.settings
        return ABC(dim, rng, s.population, s.limit or None)
