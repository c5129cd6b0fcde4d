"""Imperialist competitive algorithm (Atashpaz-Gargari & Lucas 2007), ask/tell, all colonies per batch.

Why hand-written: see :mod:`core.optim.pso` (no maintained library offers ICA
with a batched objective).

Countries are points of ``[0, 1]^dim``. The best ``n_empires`` become
imperialists; colonies are dealt to them in proportion to their power. Per
iteration every colony moves toward its imperialist (assimilation: a uniform
step of up to ``beta`` times the distance, plus a perpendicular-ish deviation
of relative size ``tan(gamma)``), some colonies revolt (re-drawn at random),
a colony better than its imperialist takes its place, and the weakest colony
of the weakest empire goes to an empire drawn with probability proportional to
its power. An empire without colonies falls: its imperialist becomes a colony
of the winner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.optim.base import register_learner
from core.optim.population import PopulationLearner, PopulationSettings


class ICA:
    """Minimiser over ``[0, 1]^dim``; each ask is every colony (n - n_empires points; the first ask all n)."""

    def __init__(self, dim: int, rng: np.random.Generator, n: int = 30, n_empires: int = 5, beta: float = 2.0,
                 gamma: float = np.pi / 4, revolution: float = 0.1, zeta: float = 0.1) -> None:
        self.rng, self.dim, self.n = rng, dim, n
        self.n_emp, self.beta, self.gamma, self.rev, self.zeta = n_empires, beta, gamma, revolution, zeta
        self.started = False
        self.best_x, self.best_f = np.full(dim, 0.5), np.inf

    def ask(self) -> np.ndarray:
        if not self.started:
            return self.rng.random((self.n, self.dim))
        imp = self.imp_x[self.owner]
        d = imp - self.col_x
        step = self.beta * self.rng.random((len(d), 1)) * d
        dev = self.rng.normal(size=d.shape) * np.linalg.norm(d, axis=1, keepdims=True) * np.tan(self.gamma) / np.sqrt(self.dim)
        x = self.col_x + step + self.rng.random((len(d), 1)) * dev
        revolt = self.rng.random(len(d)) < self.rev
        x[revolt] = self.rng.random((int(revolt.sum()), self.dim))
        return np.clip(x, 0.0, 1.0)

    def _track(self, x: np.ndarray, cost: np.ndarray) -> None:
        i = int(np.argmin(cost))
        if cost[i] < self.best_f:
            self.best_f, self.best_x = float(cost[i]), x[i].copy()

    def tell(self, x: np.ndarray, cost: np.ndarray) -> None:
        self._track(x, cost)
        if not self.started:
            self._found(x, cost)
            return
        n = len(cost)
        # moved colonies replace the old ones (assimilation is not greedy in ICA)
        self.col_x[:n], self.col_f[:n] = x, cost
        # a colony better than its imperialist swaps with it
        for c in np.argsort(self.col_f):
            e = self.owner[c]
            if self.col_f[c] < self.imp_f[e]:
                self.col_x[c], self.imp_x[e] = self.imp_x[e].copy(), self.col_x[c].copy()
                self.col_f[c], self.imp_f[e] = self.imp_f[e], self.col_f[c]
        self._compete()

    def _found(self, x: np.ndarray, cost: np.ndarray) -> None:
        order = np.argsort(cost)
        n_emp = min(self.n_emp, max(1, len(cost) // 2))
        self.imp_x, self.imp_f = x[order[:n_emp]].copy(), cost[order[:n_emp]].copy()
        self.col_x, self.col_f = x[order[n_emp:]].copy(), cost[order[n_emp:]].copy()
        power = self.imp_f.max() - self.imp_f + 1e-12
        counts = np.floor(power / power.sum() * len(self.col_f)).astype(int)
        counts[0] += len(self.col_f) - counts.sum()
        self.owner = np.repeat(np.arange(n_emp), counts)
        self.rng.shuffle(self.owner)
        self.started = True

    def _compete(self) -> None:
        n_emp = len(self.imp_f)
        if n_emp < 2:
            return
        total = np.array([self.imp_f[e] + self.zeta * (self.col_f[self.owner == e].mean()
                          if np.any(self.owner == e) else 0.0) for e in range(n_emp)])
        weakest = int(np.argmax(total))
        power = total.max() - total
        if power.sum() <= 0:
            return
        mine = np.flatnonzero(self.owner == weakest)
        prob = power / power.sum()
        winner = int(self.rng.choice(n_emp, p=prob))
        if mine.size:
            c = mine[np.argmax(self.col_f[mine])]
            self.owner[c] = winner
        if not np.any(self.owner == weakest):
            # the empire falls: its imperialist becomes a colony of the winner
            self.col_x = np.vstack([self.col_x, self.imp_x[weakest]])
            self.col_f = np.append(self.col_f, self.imp_f[weakest])
            self.owner = np.append(self.owner, winner)
            keep = np.arange(n_emp) != weakest
            self.imp_x, self.imp_f = self.imp_x[keep], self.imp_f[keep]
            self.owner = np.where(self.owner > weakest, self.owner - 1, self.owner)

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self.best_x, self.best_f


@dataclass
class ICASettings(PopulationSettings):
    """ICA: empires, assimilation coefficient, deviation angle, revolution rate, colony weight.

    Attributes
    ----------
    n_empires : int
        Imperialists (the best countries of the first population).
    beta : float
        Assimilation: a colony steps up to beta times its distance toward its imperialist.
    gamma : float
        Deviation angle (rad) of the assimilation step.
    revolution : float
        Share of colonies re-drawn at random per iteration.
    zeta : float
        Weight of the colonies' mean cost in an empire's power.
    """

    n_empires: int = 5
    beta: float = 2.0
    gamma: float = 0.785
    revolution: float = 0.1
    zeta: float = 0.1


@register_learner
class ICALearner(PopulationLearner):
    """UPG network trained by the imperialist competitive algorithm (the paper's "UPGNN + ICA")."""

    name = "ica"
    Settings = ICASettings

    def make_optimizer(self, dim: int, rng: np.random.Generator) -> ICA:
        s = self.settings
        return ICA(dim, rng, s.population, s.n_empires, s.beta, s.gamma, s.revolution, s.zeta)
