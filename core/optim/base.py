"""The learner interface: settings, progress reports, cancellation and the registry.

Every learner turns a clip's robot joint trajectories into a
:class:`~core.upg.model.LearnedMotion` (a UPG network that plays back as a
dynamical system)::

    from core.optim import fit
    motion = fit(trajectory, "fast", seed=0)

Cancellation (one mechanism, for GUI and CLI alike): the ``progress`` callable
receives a :class:`ProgressInfo` once per iteration of the learner; if it
returns ``False`` the learner raises :class:`core.errors.CancelledError`
before doing any further rollout. Any other return value (``None``, ``True``)
continues. The callable may also raise ``CancelledError`` itself; it
propagates unchanged.

Settings are dataclasses (``Learner.Settings``) whose fields have plain types
and defaults, so a settings form can be built from :func:`dataclasses.fields`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Callable, ClassVar

import numpy as np

from core.errors import CancelledError, UPGError
from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion


class LearnError(UPGError, ValueError):
    """A trajectory cannot be learned (no valid samples, unknown learner, bad setting)."""


@dataclass
class ProgressInfo:
    """What a learner reports once per iteration (for the GUI's training panel).

    Attributes
    ----------
    learner : str
        Registry name of the learner.
    iteration : int
        0-based iteration counter of the current stage.
    loss : float
        Current mean NRMSE% over the joints being trained (lower is better).
    frequencies_hz : dict of str to list of float
        Current oscillator frequencies (Hz) per joint.
    amplitudes : dict of str to list of float
        Current oscillator amplitudes (degrees, the largest of each oscillator's schedule) per joint.
    stage : str
        Free text naming the stage ("offset", "unit 2", "refine" ...).
    rollouts : int
        Rollouts used so far (per joint).
    """

    learner: str
    iteration: int
    loss: float
    frequencies_hz: dict[str, list[float]] = field(default_factory=dict)
    amplitudes: dict[str, list[float]] = field(default_factory=dict)
    stage: str = ""
    rollouts: int = 0


ProgressCallback = Callable[[ProgressInfo], "bool | None"]


@dataclass
class LearnerSettings:
    """Settings common to every learner (model structure and integration).

    Attributes
    ----------
    dt : float
        Integration step (s) of training rollouts and of the returned motion.
    b, d : float
        Discrete part stiffness and soft-start rate (1/s).
    a, c : float
        Hopf radial gain and amplitude-follow rate (1/s).
    max_oscillators : int
        Most oscillators per joint: harmonics 1..H of the motion's one clock.
    min_range_deg : float
        Joints whose valid samples span less than this are not scored; they
        still get the structure, and a joint that does not move at all is
        held at its value (metrics.md: 10).
    f_min_hz, f_max_hz : float
        Band of the clock's search (Hz).
    min_cycles : float
        Shortest loop, in cycles of the clock.
    envelope_level : float
        The loop is where the waving's envelope stays above this share of its peak.
    goal_step_s : float
        Spacing (s) of the candidate goal-change times.
    max_goals : int
        Most goals per motion.
    b : float
        Discrete stiffness (1/s); 0 lets the information criterion pick it.

    The structure (clock, loop, goal changes: :mod:`core.optim.compact`) is
    the same for every learner; the learners differ in how they fit its numbers.
    """

    dt: float = 0.01
    b: float = 0.0
    d: float = 10.0
    a: float = 10.0
    c: float = 5.0
    max_oscillators: int = 3
    min_range_deg: float = 10.0
    f_min_hz: float = 0.4
    f_max_hz: float = 4.0
    min_cycles: float = 1.5
    envelope_level: float = 0.5
    goal_step_s: float = 1.0 / 15.0
    max_goals: int = 16


class Learner:
    """Base class: subclasses set ``name``, ``Settings`` and implement :meth:`_fit`."""

    name: ClassVar[str] = ""
    Settings: ClassVar[type] = LearnerSettings

    def __init__(self, settings: LearnerSettings | None = None) -> None:
        self.settings = settings if settings is not None else self.Settings()
        if not isinstance(self.settings, self.Settings):
            raise LearnError(f"learner {self.name!r} needs {self.Settings.__name__}, got {type(settings).__name__}")

    def fit(self, trajectories: JointTrajectory, progress: ProgressCallback | None = None,
            seed: int = 0) -> LearnedMotion:
        """Learn one clip.

        Parameters
        ----------
        trajectories : JointTrajectory
            Robot joint angles (degrees), shape (n_frames, n_joints); invalid samples are ignored.
        progress : callable, optional
            Called once per iteration with a :class:`ProgressInfo`; return ``False`` to cancel.
        seed : int
            Seed of every random choice; the same seed gives the same motion.

        Returns
        -------
        LearnedMotion
            ``meta`` holds the learner name, settings, seed and training time.

        Raises
        ------
        CancelledError
            The progress callable asked to stop.
        LearnError
            The trajectory holds fewer than 2 valid frames.
        """
        from core.optim.data import prepare

        t0 = time.perf_counter()
        problem = prepare(trajectories, self.settings)
        reporter = Reporter(self.name, progress)
        rng = np.random.default_rng(seed)
        motion = self._fit(problem, reporter, rng)
        motion.meta.update({
            "optimizer": self.name, "settings": asdict(self.settings), "seed": int(seed),
            "train_time_s": time.perf_counter() - t0, "source": trajectories.source,
        })
        return motion

    def _fit(self, problem, reporter: "Reporter", rng: np.random.Generator) -> LearnedMotion:
        raise NotImplementedError


class Reporter:
    """Forwards progress to the caller's callable and turns ``False`` into cancellation."""

    def __init__(self, learner: str, progress: ProgressCallback | None) -> None:
        self.learner = learner
        self.progress = progress
        self.iteration = 0

    def __call__(self, loss: float, frequencies_hz: dict | None = None, amplitudes: dict | None = None,
                 stage: str = "", rollouts: int = 0) -> None:
        """Report one iteration; raises CancelledError if the callable returned False."""
        if self.progress is not None:
            info = ProgressInfo(self.learner, self.iteration, float(loss), frequencies_hz or {},
                                amplitudes or {}, stage, int(rollouts))
            if self.progress(info) is False:
                raise CancelledError(f"{self.learner} training cancelled at iteration {self.iteration}")
        self.iteration += 1


_REGISTRY: dict[str, type[Learner]] = {}


def register_learner(cls: type[Learner]) -> type[Learner]:
    """Class decorator adding a learner to the registry under ``cls.name``."""
    _REGISTRY[cls.name] = cls
    return cls


def learners() -> dict[str, type[Learner]]:
    """Registry name -> learner class (``fast``, ``enac``, ``pso``, ``ica``, ``abc``, ``cmaes``)."""
    import core.optim.learners  # noqa: F401  (registers every learner)

    return dict(_REGISTRY)


def get_learner(name: str) -> type[Learner]:
    """The learner class registered as ``name``; LearnError lists the known names."""
    table = learners()
    if name not in table:
        raise LearnError(f"unknown optimizer {name!r}; choose one of {', '.join(table)}")
    return table[name]


def default_settings(name: str) -> LearnerSettings:
    """A fresh default settings dataclass of learner ``name``."""
    return get_learner(name).Settings()


def fit(trajectories: JointTrajectory, optimizer: str = "fast", settings: LearnerSettings | None = None,
        progress: ProgressCallback | None = None, seed: int = 0) -> LearnedMotion:
    """Learn ``trajectories`` with the learner registered as ``optimizer`` (see :meth:`Learner.fit`)."""
    return get_learner(optimizer)(settings).fit(trajectories, progress=progress, seed=seed)
