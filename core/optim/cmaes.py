"""CMA-ES through the ``cma`` package (ask/tell), each generation in the shared batched rollout."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np


from core.optim.base import register_learner
from core.optim.population import PopulationLearner, PopulationSettings


class CMAES:
    """``cma.CMAEvolutionStrategy`` over ``[0, 1]^dim`` from the box centre.

    The box is enforced by clipping the asked points (the clipped point is
    evaluated, the unclipped one told, plus a quadratic penalty on the distance
    outside): ``cma``'s own ``bounds`` transformation costs more per generation
    than the batched rollout itself. A generation cut short by the budget is
    scored (it counts towards the best point) but not told to CMA, which needs
    whole generations.
    """

    def __init__(self, dim: int, rng: np.random.Generator, n: int = 30, sigma0: float = 0.3) -> None:
        seed = int(rng.integers(1, 2**31 - 1))  # cma treats seed 0 as "random"
        opts = {"popsize": n, "seed": seed, "verbose": -9}
        with warnings.catch_warnings():
            # Imported here, not at module level: cma pulls in scipy.stats (~1 s),
            # which every `python -m core` start would otherwise pay.
            warnings.simplefilter("ignore")  # "could not import matplotlib": plotting is not used
            import cma

            self.es = cma.CMAEvolutionStrategy(np.full(dim, 0.5), sigma0, opts)
        self.n = n
        self.best_x = np.full(dim, 0.5)
        self.best_f = np.inf

    def ask(self) -> np.ndarray:
        self.raw = np.asarray(self.es.ask())
        return np.clip(self.raw, 0.0, 1.0)

    def tell(self, x: np.ndarray, cost: np.ndarray) -> None:
        i = int(np.argmin(cost))
        if cost[i] < self.best_f:
            self.best_f, self.best_x = float(cost[i]), np.asarray(x[i]).copy()
        if len(cost) == self.n:
            outside = np.sum((self.raw - x) ** 2, axis=1)
            self.es.tell(list(self.raw), list(map(float, cost + 100.0 * outside)))

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self.best_x, self.best_f


@dataclass
class CMAESSettings(PopulationSettings):
    """CMA-ES: the initial step size.

    Attributes
    ----------
    sigma0 : float
        Initial step size, in units of the search box (0-1 per coordinate).
    """

    sigma0: float = 0.3


@register_learner
class CMAESLearner(PopulationLearner):
    """UPG network trained by CMA-ES (package ``cma``)."""

    name = "cmaes"
    Settings = CMAESSettings

    def make_optimizer(self, dim: int, rng: np.random.Generator) -> CMAES:
        return CMAES(dim, rng, self.settings.population, self.settings.sigma0)
