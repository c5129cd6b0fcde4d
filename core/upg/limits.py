"""Bounds on a learned motion, so that no motion file can make playback do unbounded work.

Every :class:`~core.upg.model.LearnedMotion` is checked against these limits
when it is built (``LearnedMotion.__post_init__`` calls
:func:`check_motion_bounds`), so the same limits hold for motion JSON files,
motions stored in a library (``core.io.library.validate`` builds them through
``LearnedMotion.from_dict``) and motions the learners return.

Why these numbers
-----------------
*What the learners produce.* Every learner lays all joints of a clip on the
same knots (``core.optim.parametrisation.knots``): goal knots every
``goal_spacing_s`` (0.1 s fast, 0.2 s eNAC, 0.25 s population learners) and
amplitude knots every ``amp_spacing_s`` (0.6 s), spread evenly so the spacing
is at least half the setting (>= 0.05 s); at most 2 oscillators per joint
(fast, population learners) or 3 units (eNAC); rates b, d, a, c of 20, 10, 10,
5 1/s; dt 0.01 s; fundamentals 0.5-2.5 Hz. A ten-minute take at the finest
default spacing has 12,000 goal knots per joint. The limits leave a wide
margin over all of that.

*What the player can step.* :class:`~core.upg.player.MotionPlayer` splits a
tick at every schedule knot and every loop wrap, so the work of one tick grows
with the number of knots it crosses; building the player (in the engine
thread, when a motion starts) fills a table of schedule events x joints x
(1 + oscillators). Measured with ``python -m core.upg.limits`` (and, for the
first and last line, the same loop on those motions) on the project's 2-core
development machine on 2026-12-16, load average 0.6-2 from other engineers'
work, at tempo 2 (the GUI's maximum) with 10 ms ticks:

* a 10 s learner-shaped motion (18 joints x 2 oscillators, knots every 0.1 s):
  build 1.2 ms, step mean 0.15 ms;
* the worst motion these limits admit for the step (:func:`worst_step_motion`:
  32 joints x 8 oscillators at up to 25 Hz, 16 knots packed into 20 ms of
  every 0.1 s, so one tick crosses 16 of them): step mean 0.16-0.18 ms, p99
  0.65-0.80 ms, max 0.9-1.2 ms over 2000 ticks, build 1.5 ms;
* the largest schedule table admitted (a ten-minute motion, 12,000 knots on
  18 joints x 3 oscillators, ~860,000 cells): build 61 ms, step mean 0.16 ms.

With the machine far busier (load average 8 on its 2 cores) the worst
motion's step measured mean 0.9-1.4 ms, p99 9-10 ms, max 13-26 ms, and the
learner-shaped one's mean 0.22 ms, p99 4.5 ms, max 38 ms: the tails there are
the scheduler's, not the motion's.

Before these limits, ``"duration": 1e-300`` made the first step loop ~10^297
times (the engine thread never returned), and 10^6 knots took seconds to
build and to step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # model.py imports this module
    from core.upg.model import LearnedMotion

#: Most joints a motion may model (the Bioloid has 18).
MAX_JOINTS = 32
#: Most oscillators per joint (learners make 2-3).
MAX_OSCILLATORS_PER_JOINT = 8
#: Most knots in one goal or amplitude schedule (a ten-minute take at 0.05 s spacing).
MAX_KNOTS_PER_SCHEDULE = 12_000
#: Closest two knots of one schedule may be (s of motion time): one 100 Hz tick.
MIN_KNOT_SPACING_S = 0.01
#: Most distinct knot times (all joints and schedules together) in any window of
#: :data:`KNOT_WINDOW_S` of motion time: each one is a split of the player's tick.
MAX_KNOTS_PER_WINDOW = 16
KNOT_WINDOW_S = 0.1
#: Most cells of the player's schedule table: events x joints x (1 + oscillators).
MAX_SCHEDULE_CELLS = 1_000_000
#: Motion length (s): at least one 100 Hz tick, at most an hour.
MIN_DURATION_S = 0.01
MAX_DURATION_S = 3600.0
#: Integration step (s) of the model's rollouts (learners use 0.01).
MIN_DT_S = 0.0005
MAX_DT_S = 0.05
#: Clock angular frequency (rad/s): a period between about 100 min and 40 ms.
MIN_OMEGA = 1e-3
MAX_OMEGA = 2 * math.pi * 25.0
#: Fastest oscillator (freq_ratio * omega, rad/s): 25 Hz, half the Nyquist rate of a 100 Hz tick.
MAX_OSCILLATOR_OMEGA = 2 * math.pi * 25.0
#: Rates b, d, a, c (1/s): settling times between about 5 minutes and 4 ms.
MIN_RATE = 0.01
MAX_RATE = 1000.0
#: Largest |y0|, |goal| and amplitude (degrees): ten turns, far past any joint's range.
MAX_ABS_ANGLE_DEG = 3600.0


def _in_range(value: float, low: float, high: float, where: str, field: str, unit: str) -> None:
    if not (low <= value <= high):
        raise ValueError(f"{where}field {field!r} is {value!r}; it must be in [{low:g}, {high:g}] {unit}".rstrip())


def check_duration(duration: float) -> None:
    """The motion's duration within the limits (ValueError naming the field otherwise)."""
    _in_range(float(duration), MIN_DURATION_S, MAX_DURATION_S, "", "duration", "s")


def _check_schedule(times: np.ndarray, where: str, field: str) -> None:
    if times.size > MAX_KNOTS_PER_SCHEDULE:
        raise ValueError(f"{where}field {field!r} has {times.size} knots; at most {MAX_KNOTS_PER_SCHEDULE}")
    if times.size > 1:
        gaps = np.diff(times)
        k = int(np.argmin(gaps))
        if gaps[k] < MIN_KNOT_SPACING_S:
            raise ValueError(f"{where}field {field!r}: knots {k} and {k + 1} (t = {times[k]!r} and "
                             f"{times[k + 1]!r} s) are {gaps[k]:.3g} s apart; the minimum is "
                             f"{MIN_KNOT_SPACING_S:g} s")


def _check_angles(values: np.ndarray, where: str, field: str) -> None:
    if values.size and float(np.max(np.abs(values))) > MAX_ABS_ANGLE_DEG:
        raise ValueError(f"{where}field {field!r} holds {float(np.max(np.abs(values))):.6g} degrees; "
                         f"at most {MAX_ABS_ANGLE_DEG:g} in magnitude")


def check_motion_bounds(motion: Any) -> None:
    """Raise ``ValueError`` naming the joint and field if ``motion`` is outside the limits above.

    Parameters
    ----------
    motion : LearnedMotion
        Already checked for types, shapes, finiteness and increasing knots
        (``LearnedMotion`` does that); this adds the bounds on the work.
    """
    joints = tuple(motion.joints)
    if len(joints) > MAX_JOINTS:
        raise ValueError(f"field 'joints' lists {len(joints)} joints; at most {MAX_JOINTS}")
    _in_range(float(motion.duration), MIN_DURATION_S, MAX_DURATION_S, "", "duration", "s")
    _in_range(float(motion.dt), MIN_DT_S, MAX_DT_S, "", "dt", "s")
    _in_range(float(motion.omega), MIN_OMEGA, MAX_OMEGA, "", "omega", "rad/s")
    knots = [np.zeros(1)]
    most_osc = 0
    for joint in joints:
        where = f"joint {joint.name!r}: "
        disc, rhy = joint.discrete, joint.rhythmic
        for field in ("b", "d"):
            _in_range(float(getattr(disc, field)), MIN_RATE, MAX_RATE, where, field, "1/s")
        for field in ("a", "c"):
            _in_range(float(getattr(rhy, field)), MIN_RATE, MAX_RATE, where, field, "1/s")
        _check_schedule(disc.goal_times, where, "goal_times")
        _check_schedule(rhy.amp_times, where, "amp_times")
        _check_angles(np.array([disc.y0], dtype=np.float64), where, "y0")
        _check_angles(disc.goals, where, "goals")
        _check_angles(rhy.amplitudes, where, "amplitudes")
        n_osc = int(rhy.freq_ratio.shape[0])
        if n_osc > MAX_OSCILLATORS_PER_JOINT:
            raise ValueError(f"{where}field 'freq_ratio' lists {n_osc} oscillators; at most "
                             f"{MAX_OSCILLATORS_PER_JOINT}")
        if n_osc and float(rhy.freq_ratio.max()) * float(motion.omega) > MAX_OSCILLATOR_OMEGA * (1 + 1e-12):
            # in Python floats: an overflow gives inf, not a numpy warning
            fastest_hz = float(rhy.freq_ratio.max()) * float(motion.omega) / (2 * math.pi)
            raise ValueError(f"{where}field 'freq_ratio': an oscillator at {rhy.freq_ratio.max():.6g} x omega "
                             f"runs at {fastest_hz:.4g} Hz; at most "
                             f"{MAX_OSCILLATOR_OMEGA / (2 * math.pi):g} Hz")
        most_osc = max(most_osc, n_osc)
        ramps = getattr(disc, "ramps", None)
        knots += [disc.goal_times, rhy.amp_times]
        if ramps is not None and np.any(ramps > 0):
            knots.append((disc.goal_times + ramps)[ramps > 0])   # a ramp's end is an event of the player too
    events = np.unique(np.concatenate(knots))
    events = events[events < motion.duration]
    cells = events.size * max(len(joints), 1) * (1 + most_osc)
    if cells > MAX_SCHEDULE_CELLS:
        raise ValueError(f"schedules: {events.size} distinct knot times x {len(joints)} joints x "
                         f"(1 + {most_osc} oscillators) = {cells} table cells; at most {MAX_SCHEDULE_CELLS} "
                         "(use fewer or shared knots)")
    crowd = np.searchsorted(events, events + KNOT_WINDOW_S, side="left") - np.arange(events.size)
    k = int(np.argmax(crowd))
    if crowd[k] > MAX_KNOTS_PER_WINDOW:
        raise ValueError(f"schedules: {int(crowd[k])} distinct knot times (of all joints) fall within "
                         f"{KNOT_WINDOW_S:g} s from t = {events[k]:.6g} s; at most {MAX_KNOTS_PER_WINDOW} "
                         "(each one splits a playback tick)")


def worst_step_motion() -> "LearnedMotion":
    """The motion these limits admit that makes the player's step costliest (for the measurement and tests).

    32 joints x 8 oscillators at 25 Hz; every joint's goal and amplitude knots
    0.101 s apart, offset so that 16 distinct knot times fall in the first
    20 ms of every 0.101 s; a 0.505 s loop.
    """
    from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart

    period = KNOT_WINDOW_S * 1.01  # clusters a little more than one window apart: 16 in every window
    duration, omega = 5 * period, MAX_OSCILLATOR_OMEGA / MAX_OSCILLATORS_PER_JOINT
    rng = np.random.default_rng(0)
    per_joint = MAX_KNOTS_PER_WINDOW // 2  # distinct offsets: half goal knots, half amplitude knots
    joints = []
    for j in range(MAX_JOINTS):
        base = np.arange(5) * period
        goal_times = base + (j % per_joint) * 0.00125
        amp_times = base + (j % per_joint) * 0.00125 + 0.01
        goal_times[0] = amp_times[0] = 0.0
        m = MAX_OSCILLATORS_PER_JOINT
        joints.append(JointModel(
            f"j{j}",
            DiscretePart(0.0, goal_times, rng.uniform(-60, 60, goal_times.size), b=MAX_RATE, d=MAX_RATE),
            RhythmicPart(np.arange(1.0, m + 1), rng.uniform(-3, 3, m), amp_times,
                         rng.uniform(0, 20, (m, amp_times.size)), a=MAX_RATE / 2, c=MAX_RATE / 3)))
    return LearnedMotion(tuple(joints), omega=omega, duration=duration, dt=MIN_DT_S)


def _measure() -> None:  # pragma: no cover - a measurement, run by hand: python -m core.upg.limits
    import time

    from core.upg.player import MotionPlayer

    motion = worst_step_motion()
    t0 = time.perf_counter()
    player = MotionPlayer(motion, loop=True)
    build = time.perf_counter() - t0
    player.set_tempo(2.0, smooth=False)
    steps = []
    for _ in range(2000):
        t0 = time.perf_counter()
        player.step(0.01)
        steps.append(time.perf_counter() - t0)
    steps = np.array(steps) * 1e3
    print(f"worst step motion ({MAX_JOINTS} joints x {MAX_OSCILLATORS_PER_JOINT} oscillators, "
          f"{MAX_KNOTS_PER_WINDOW} knots per {KNOT_WINDOW_S:g} s), tempo 2, 10 ms ticks: build {build * 1e3:.1f} ms, "
          f"step mean {steps.mean():.3f} ms, p99 {np.percentile(steps, 99):.3f} ms, max {steps.max():.3f} ms")


if __name__ == "__main__":  # pragma: no cover
    _measure()
