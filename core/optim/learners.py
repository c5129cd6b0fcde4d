"""Imports every learner module so that each registers itself (see :func:`core.optim.base.learners`)."""

from core.optim import abc, cmaes, enac, fast, ica, pso  # noqa: F401
