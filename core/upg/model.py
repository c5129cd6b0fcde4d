"""The learned-motion model: plain data that the library stores and playback runs.

A :class:`LearnedMotion` is a network of unit pattern generators, one
:class:`JointModel` per robot joint. Each joint has

* a discrete, goal-directed part (``DiscretePart``): the offset trajectory,
  a critically damped system driven by a *schedule of goals* (the raise, hold
  and lower of an arm are goal changes). Schema 2 lets a goal change *ramp*:
  the goal moves linearly from the previous goal to the new one over
  ``ramps[k]`` seconds (0: a step). Through the critically damped lag a ramp
  gives the S-shaped, bell-velocity movement of a human reach (one goal per
  raise instead of a staircase of steps);
* a rhythmic part (``RhythmicPart``): M Hopf oscillators centred on the
  discrete output, each at ``freq_ratio[i]`` times the shared clock frequency
  ``omega`` and locked to the clock at phase offset ``phase[i]``, with an
  amplitude that follows a schedule (so waving can start and stop).

Schedules are piecewise constant: value ``k`` becomes the target at
``times[k]`` seconds of motion time (``times[0] == 0``); the dynamics make the
output move smoothly between targets. Everything is numbers and lists, so a
motion round-trips through JSON exactly (floats are written with ``repr``
precision by :mod:`json`).

**Sections** (schema 2): a motion records its *loop*, the steady rhythmic
section ``[loop_start, loop_end)`` where goals are held and the oscillators run
at a constant amplitude; before it lies the *intro* (rest, raise), after it the
*outro* (lower). A loop that lasts to the end of the demonstration (``loop_end``
None) has no outro. A purely discrete motion has no loop (``loop_start`` None).
Motions of schema 1 (dense goal grids, no sections) load as motions without a loop.

This module holds :class:`LearnedMotion` and its derived queries (sections,
moving joints); the joint parts and :class:`Section` are defined in
:mod:`core.upg.model_parts`, the plain-data form (schema versions, writing,
reading and checking a motion dict) in :mod:`core.upg.model_schema`. Every
name imports from here as before.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from core.upg.limits import check_motion_bounds
from core.upg.model_parts import DiscretePart, JointModel, RhythmicPart, Section  # noqa: F401 - re-exported
from core.upg.model_schema import (  # noqa: F401 - re-exported: callers import them from here
    READABLE_SCHEMAS, SCHEMA_VERSION, motion_from_dict, motion_to_dict)


@dataclass
class LearnedMotion:
    """A whole-robot learned motion.

    Attributes
    ----------
    joints : tuple of JointModel
        One per modelled joint; joints of the robot not listed hold their rest pose.
    omega : float
        Clock angular frequency (rad/s) at tempo 1: the motion's fundamental.
    duration : float
        Length (s) of the demonstration; playback loops or stops after it.
    dt : float
        Integration step (s) the model was trained and evaluated with.
    meta : dict
        JSON-safe: robot profile, optimiser and settings, seed, metrics, source.
    loop_start : float or None
        Start (s) of the loop section; None: no loop (a purely discrete motion).
    loop_end : float or None
        End (s) of the loop; None with a ``loop_start``: the loop lasts to the end (no outro).
    """

    joints: tuple[JointModel, ...]
    omega: float
    duration: float
    dt: float = 0.005
    meta: dict = field(default_factory=dict)
    loop_start: float | None = None
    loop_end: float | None = None

    def __post_init__(self) -> None:
        self.joints = tuple(self.joints)
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ValueError("joint names must be unique")
        if not (math.isfinite(self.omega) and self.omega > 0):
            raise ValueError("field 'omega' must be positive")
        if not (self.duration > 0 and self.dt > 0):
            raise ValueError("fields 'duration' and 'dt' must be positive")
        self._check_sections()
        check_motion_bounds(self)  # bounds on the work playback does (core/upg/limits.py)

    def _check_sections(self) -> None:
        ls, le = self.loop_start, self.loop_end
        if ls is None:
            if le is not None:
                raise ValueError("field 'sections': an outro needs a loop before it")
            return
        if not (math.isfinite(ls) and 0.0 <= ls < self.duration):
            raise ValueError(f"field 'sections': loop start {ls!r} must lie in [0, duration {self.duration!r})")
        if le is not None and not (math.isfinite(le) and ls < le < self.duration):
            raise ValueError(f"field 'sections': loop end {le!r} must lie between the loop start {ls!r} "
                             f"and the duration {self.duration!r}")

    @property
    def has_loop(self) -> bool:
        """The motion has a steady rhythmic section to hold (sustain)."""
        return self.loop_start is not None

    @property
    def sections(self) -> tuple[Section, ...]:
        """``intro`` (if the loop starts after 0), ``loop``, ``outro`` (if the loop ends before the end).

        A motion without a loop is one ``intro`` spanning it all.
        """
        if self.loop_start is None:
            return (Section("intro", 0.0, float(self.duration)),)
        end = float(self.duration if self.loop_end is None else self.loop_end)
        out = []
        if self.loop_start > 0:
            out.append(Section("intro", 0.0, float(self.loop_start)))
        out.append(Section("loop", float(self.loop_start), end))
        if self.loop_end is not None:
            out.append(Section("outro", end, float(self.duration)))
        return tuple(out)

    def section(self, name: str) -> Section | None:
        """The section called ``name``, or None."""
        return next((s for s in self.sections if s.name == name), None)

    def moving_joint_names(self, tol_deg: float = 0.5) -> tuple[str, ...]:
        """Joints the motion moves: an oscillator with an amplitude, or goals spanning over ``tol_deg``.

        A learner models every joint of the robot; the ones the performer did not move (a Bioloid's
        legs, standing) are constant goals at their pose, and a whole-motion offset must leave them.
        """
        out = []
        for j in self.joints:
            values = np.append(j.discrete.goals, j.discrete.y0)
            if np.ptp(values) > tol_deg or np.any(j.rhythmic.amplitudes > 0):
                out.append(j.name)
        return tuple(out)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def joint(self, name: str) -> JointModel:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"motion has no joint {name!r}")

    # --- plain-data form -----------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-safe dict (lists of floats), including ``schema_version`` (:mod:`core.upg.model_schema`)."""
        return motion_to_dict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "LearnedMotion":
        """Validate and build; ``ValueError`` names the joint and field at fault (:mod:`core.upg.model_schema`)."""
        return motion_from_dict(cls, data)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_json(cls, text: str) -> "LearnedMotion":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"not JSON: {exc}") from None
        return cls.from_dict(data)
