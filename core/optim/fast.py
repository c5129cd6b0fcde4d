"""The fast learner: the compact UPG network of a clip, solved by linear least squares.

1. **Structure** (:func:`core.optim.compact.find_structure`, shared with every
   learner): one clock for the body, the loop (the steady rhythmic section)
   and the goal-change times, chosen by an information criterion.
2. **Numbers**: inside the structure the rollout is linear in each joint's
   initial value, goals and the oscillators' cos/sin coefficients (the goal
   columns are exact rollouts of unit goal steps, the rhythm columns the
   rollout's closed-form radius response), so one small least-squares solve
   per joint gives them; harmonics the criterion does not pay for are dropped.

Nothing is random: the seed is only recorded. A clip of a few seconds takes
milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.optim.base import Learner, LearnerSettings, register_learner
from core.optim.compact_fit import build_compact_motion, fit_all


@dataclass
class FastSettings(LearnerSettings):
    """Fast learner settings: the structure fields of :class:`LearnerSettings` are all it needs."""


@register_learner
class FastLearner(Learner):
    """Least-squares learner (see module docstring)."""

    name = "fast"
    Settings = FastSettings

    def _fit(self, problem, reporter, rng):
        s = self.settings
        st, fits, const = fit_all(problem, s)
        motion = build_compact_motion(st, fits, problem.duration, s, const)
        if fits:
            freqs = {f.name: (f.harmonics * st.omega / (2 * np.pi)).tolist() for f in fits}
            amps = {f.name: f.amplitudes.tolist() for f in fits}
            reporter(float(np.mean([f.nrmse for f in fits])), freqs, amps, stage="least squares")
        return motion
