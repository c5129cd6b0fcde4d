"""The parts a learned motion is built of: one joint's discrete and rhythmic UPG, and a section span.

:class:`DiscretePart`, :class:`RhythmicPart` and :class:`JointModel` are the
per-joint data of a :class:`~core.upg.model.LearnedMotion` (see that module's
docstring for what the goals, ramps and oscillator schedules mean);
:class:`Section` is one ``intro``/``loop``/``outro`` span of it. They live apart
from :mod:`core.upg.model` so that the whole-motion class, its plain-data form
(:mod:`core.upg.model_schema`) and these field-checked parts each stay one
idea; import them from :mod:`core.upg.model` as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _arr(value, name: str, ndim: int) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"field {name!r} must be numeric") from None
    if a.ndim != ndim:
        raise ValueError(f"field {name!r} must be {ndim}-D, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"field {name!r} holds non-finite values")
    return a


def _schedule_times(t: np.ndarray, name: str) -> None:
    if t.size == 0 or t[0] != 0.0:
        raise ValueError(f"field {name!r} must start at 0")
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"field {name!r} must be strictly increasing")


@dataclass
class DiscretePart:
    """Goal-directed part of one joint's UPG.

    Attributes
    ----------
    y0 : float
        Initial output (degrees).
    goal_times : ndarray, shape (K,)
        Motion time (s) at which each goal becomes the target; starts at 0.
    goals : ndarray, shape (K,)
        Goals in degrees.
    b : float
        Stiffness (1/s) of the critically damped system ``v' = -(b^2/4)(y-g) - b v``.
    d : float
        Rate (1/s) of the soft-start go signal ``h' = d (1 - h)``.
    ramps : ndarray, shape (K,), optional
        Seconds over which the goal moves linearly from the previous goal to
        goal k, starting at ``goal_times[k]`` (0: at once); ``ramps[0] == 0``
        and a ramp ends before the next goal time. Default: all steps.
    """

    y0: float
    goal_times: np.ndarray
    goals: np.ndarray
    b: float = 20.0
    d: float = 10.0
    ramps: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.goal_times = _arr(self.goal_times, "goal_times", 1)
        self.goals = _arr(self.goals, "goals", 1)
        _schedule_times(self.goal_times, "goal_times")
        if self.goals.shape != self.goal_times.shape:
            raise ValueError("fields 'goals' and 'goal_times' must have the same length")
        if not (self.b > 0 and self.d > 0):
            raise ValueError("fields 'b' and 'd' must be positive")
        self.ramps = np.zeros_like(self.goal_times) if self.ramps is None else _arr(self.ramps, "ramps", 1)
        if self.ramps.shape != self.goal_times.shape:
            raise ValueError("field 'ramps' must have one entry per goal")
        if np.any(self.ramps < 0) or self.ramps[0] != 0.0:
            raise ValueError("field 'ramps' must be >= 0, and 0 for the first goal")
        ends = self.goal_times + self.ramps
        if np.any(ends[:-1] > self.goal_times[1:] + 1e-12):
            k = int(np.flatnonzero(ends[:-1] > self.goal_times[1:] + 1e-12)[0])
            raise ValueError(f"field 'ramps': the ramp to goal {k} ends at {ends[k]!r} s, after goal {k + 1} "
                             f"takes over at {self.goal_times[k + 1]!r} s")

    @property
    def has_ramps(self) -> bool:
        return bool(np.any(self.ramps > 0))

    def goal_path(self) -> tuple[np.ndarray, np.ndarray]:
        """The goal as a piecewise-linear path: knot times (s) and goal values there, shapes (P,).

        Between knots the goal moves linearly; a step shows as two knots at the same time.
        """
        times, values = [0.0], [float(self.goals[0])]
        for k in range(1, self.goals.size):
            t0, t1 = float(self.goal_times[k]), float(self.goal_times[k] + self.ramps[k])
            times += [t0, t1]
            values += [float(self.goals[k - 1]), float(self.goals[k])]
        return np.asarray(times), np.asarray(values)


@dataclass
class RhythmicPart:
    """Oscillators of one joint's UPG network (M oscillators, possibly 0).

    Attributes
    ----------
    freq_ratio : ndarray, shape (M,)
        Each oscillator's frequency over the clock's (1, 2, 3 ... for harmonics).
    phase : ndarray, shape (M,)
        Phase offset (rad) relative to ``freq_ratio[i]`` times the clock phase.
    amp_times : ndarray, shape (Ka,)
        Motion time (s) at which each amplitude column becomes the target; starts at 0.
    amplitudes : ndarray, shape (M, Ka)
        Target amplitude (degrees, the limit-cycle radius sqrt(mu)); >= 0, 0 = off.
    a : float
        Radial convergence gain of the Hopf oscillators.
    c : float
        Rate (1/s) at which the amplitude follows its target.
    """

    freq_ratio: np.ndarray
    phase: np.ndarray
    amp_times: np.ndarray
    amplitudes: np.ndarray
    a: float = 10.0
    c: float = 5.0

    def __post_init__(self) -> None:
        self.freq_ratio = _arr(self.freq_ratio, "freq_ratio", 1)
        self.phase = _arr(self.phase, "phase", 1)
        self.amp_times = _arr(self.amp_times, "amp_times", 1)
        self.amplitudes = _arr(self.amplitudes, "amplitudes", 2)
        _schedule_times(self.amp_times, "amp_times")
        m = self.freq_ratio.shape[0]
        if self.phase.shape != (m,):
            raise ValueError("field 'phase' must have one entry per oscillator")
        if self.amplitudes.shape != (m, self.amp_times.shape[0]):
            raise ValueError(f"field 'amplitudes' must have shape ({m}, {self.amp_times.shape[0]})")
        if np.any(self.freq_ratio <= 0):
            raise ValueError("field 'freq_ratio' must be positive")
        if np.any(self.amplitudes < 0):
            raise ValueError("field 'amplitudes' must be >= 0")
        if not (self.a > 0 and self.c > 0):
            raise ValueError("fields 'a' and 'c' must be positive")

    @property
    def n_oscillators(self) -> int:
        return int(self.freq_ratio.shape[0])

    @classmethod
    def empty(cls) -> "RhythmicPart":
        """No oscillators (a purely discrete joint)."""
        return cls(np.zeros(0), np.zeros(0), np.zeros(1), np.zeros((0, 1)))


@dataclass
class JointModel:
    """The UPG network of one joint."""

    name: str
    discrete: DiscretePart
    rhythmic: RhythmicPart


@dataclass(frozen=True)
class Section:
    """One span of a motion: ``intro``, ``loop`` or ``outro``, ``[start, end)`` seconds of motion time."""

    name: str
    start: float
    end: float

    @property
    def rhythmic(self) -> bool:
        """The loop is the section the oscillators hold."""
        return self.name == "loop"
