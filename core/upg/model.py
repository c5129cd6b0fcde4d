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
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from core.upg.limits import check_duration, check_motion_bounds

SCHEMA_VERSION = 2
#: Older schemas :meth:`LearnedMotion.from_dict` still reads (and upgrades in memory).
READABLE_SCHEMAS = (1, 2)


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


def _num(d: dict, key: str, where: str, positive: bool = False) -> float:
    if key not in d:
        raise ValueError(f"{where}: missing field {key!r}")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{where}: field {key!r} must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise ValueError(f"{where}: field {key!r} must be positive, got {v!r}")
    return float(v)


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
        """JSON-safe dict (lists of floats), including ``schema_version``."""
        return {
            "schema_version": SCHEMA_VERSION,
            "omega": float(self.omega),
            "duration": float(self.duration),
            "dt": float(self.dt),
            "sections": [{"name": sec.name, "start": sec.start, "end": sec.end} for sec in self.sections],
            "meta": self.meta,
            "joints": [
                {
                    "name": j.name,
                    "discrete": {
                        "y0": float(j.discrete.y0),
                        "goal_times": j.discrete.goal_times.tolist(),
                        "goals": j.discrete.goals.tolist(),
                        "b": float(j.discrete.b),
                        "d": float(j.discrete.d),
                        "ramps": j.discrete.ramps.tolist(),
                    },
                    "rhythmic": {
                        "freq_ratio": j.rhythmic.freq_ratio.tolist(),
                        "phase": j.rhythmic.phase.tolist(),
                        "amp_times": j.rhythmic.amp_times.tolist(),
                        "amplitudes": j.rhythmic.amplitudes.tolist(),
                        "a": float(j.rhythmic.a),
                        "c": float(j.rhythmic.c),
                    },
                }
                for j in self.joints
            ],
        }

    @classmethod
    def from_dict(cls, data: dict) -> "LearnedMotion":
        """Validate and build; ``ValueError`` names the joint and field at fault."""
        if not isinstance(data, dict):
            raise ValueError("motion must be a JSON object")
        version = data.get("schema_version")
        if isinstance(version, bool) or version not in READABLE_SCHEMAS:
            raise ValueError(f"unsupported motion schema_version {version!r} (this version reads "
                             f"{', '.join(map(str, READABLE_SCHEMAS))})")
        joints_raw = data.get("joints")
        if not isinstance(joints_raw, list):
            raise ValueError("field 'joints' must be a list")
        if not joints_raw:      # it would "play" for its whole duration, move nothing, and exit 0
            raise ValueError("field 'joints' is empty: a learned motion must drive at least one joint")
        joints = []
        for i, jd in enumerate(joints_raw):
            where = f"joints[{i}]"
            if not isinstance(jd, dict) or not isinstance(jd.get("name"), str):
                raise ValueError(f"{where}: must be an object with a string 'name'")
            where = f"joint {jd['name']!r}"
            dd, rd = jd.get("discrete"), jd.get("rhythmic")
            if not isinstance(dd, dict) or not isinstance(rd, dict):
                raise ValueError(f"{where}: needs 'discrete' and 'rhythmic' objects")
            try:
                disc = DiscretePart(
                    y0=_num(dd, "y0", where), goal_times=dd.get("goal_times"), goals=dd.get("goals"),
                    b=_num(dd, "b", where, True), d=_num(dd, "d", where, True),
                    ramps=_ramps_field(dd, where) if version >= 2 else None,
                )
                n_osc = len(rd.get("freq_ratio") or [])
                n_knots = len(rd.get("amp_times") or [])
                amps = np.asarray(rd.get("amplitudes", []), dtype=np.float64)
                if amps.size == 0:
                    amps = amps.reshape(n_osc, n_knots)
                rhy = RhythmicPart(
                    freq_ratio=rd.get("freq_ratio"), phase=rd.get("phase"), amp_times=rd.get("amp_times"),
                    amplitudes=amps, a=_num(rd, "a", where, True), c=_num(rd, "c", where, True),
                )
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{where}: {exc}") from None
            joints.append(JointModel(jd["name"], disc, rhy))
        meta = data.get("meta", {})
        if not isinstance(meta, dict):
            raise ValueError("field 'meta' must be an object")
        duration = _num(data, "duration", "motion", True)
        check_duration(duration)   # before the sections are checked against it
        # schema 1 had no sections: such a motion has no loop (its dense goals follow the wave)
        loop_start, loop_end = _parse_sections(data.get("sections"), duration) if version >= 2 else (None, None)
        return cls(
            joints=tuple(joints), omega=_num(data, "omega", "motion", True),
            duration=duration, dt=_num(data, "dt", "motion", True), meta=meta,
            loop_start=loop_start, loop_end=loop_end,
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_json(cls, text: str) -> "LearnedMotion":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"not JSON: {exc}") from None
        return cls.from_dict(data)


def _parse_sections(raw, duration: float) -> tuple[float | None, float | None]:
    """``sections`` of a schema-2 motion -> ``(loop_start, loop_end)``; ValueError names the field."""
    if not isinstance(raw, list) or not raw:
        raise ValueError("field 'sections' must be a non-empty list of {name, start, end} objects")
    spans = []
    for i, sec in enumerate(raw):
        where = f"sections[{i}]"
        if not isinstance(sec, dict) or sec.get("name") not in ("intro", "loop", "outro"):
            raise ValueError(f"{where}: must be an object whose 'name' is intro, loop or outro")
        spans.append((sec["name"], _num(sec, "start", where), _num(sec, "end", where)))
    names = [n for n, _, _ in spans]
    if names not in (["intro"], ["loop"], ["intro", "loop"], ["loop", "outro"], ["intro", "loop", "outro"]):
        raise ValueError(f"field 'sections': expected intro, loop, outro in that order (each optional, a loop "
                         f"for an outro), got {', '.join(names)}")
    if spans[0][1] != 0.0 or abs(spans[-1][2] - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"field 'sections' must cover the motion from 0 to its duration {duration!r}")
    for (n0, _, e0), (n1, s1, _) in zip(spans, spans[1:]):
        if s1 != e0:
            raise ValueError(f"field 'sections': {n1} must start where {n0} ends ({e0!r}), got {s1!r}")
    for n, s0, e0 in spans:
        if not e0 > s0:
            raise ValueError(f"field 'sections': {n} must end after it starts, got [{s0!r}, {e0!r}]")
    loop = next(((s0, e0) for n, s0, e0 in spans if n == "loop"), None)
    if loop is None:
        return None, None
    return loop[0], (loop[1] if names[-1] == "outro" else None)


def _ramps_field(dd: dict, where: str):
    """Schema 2's ``ramps`` list (required there: one entry per goal)."""
    if "ramps" not in dd:
        raise ValueError(f"{where}: missing field 'ramps'")
    if not isinstance(dd["ramps"], list):
        raise ValueError(f"{where}: field 'ramps' must be a list of seconds, got {dd['ramps']!r}")
    return dd["ramps"]
