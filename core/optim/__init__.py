"""Learning motions: every learner fits a clip's joint trajectories into a UPG network.

Entry points: :func:`fit` (learn with a registered learner), :func:`learners`
(name -> learner class; each has a ``Settings`` dataclass),
:func:`default_settings`. See docs/learning.md.
"""

from core.optim.base import (  # noqa: F401
    Learner,
    LearnerSettings,
    LearnError,
    ProgressInfo,
    default_settings,
    fit,
    get_learner,
    learners,
)

__all__ = ["Learner", "LearnerSettings", "LearnError", "ProgressInfo", "default_settings", "fit", "get_learner",
           "learners"]
