"""When a motion player's schedule runs, waits or jumps: intro, held loop, outro, end, looping return.

:class:`SectionClock` is the player's section logic with no dynamics in it:
given motion time, the next schedule knot and the motion's sections, it says
what the next boundary is (a knot, the loop's hold point, the end of a hold,
the motion's end) and keeps the operator's requests (hold the loop, finish).
:class:`core.upg.player.MotionPlayer` integrates the dynamics up to each
boundary and carries out what happens there.
"""

from __future__ import annotations

import numpy as np

from core.upg.held import hold_point
from core.upg.hopf import TWO_PI
from core.upg.model import LearnedMotion

#: A looping motion's return to its start keeps its peak speed under this share of the speed limit.
RETURN_SPEED_SHARE = 0.8
#: The schedule waits for that return until the critically damped step is within 1e-3 of its goal
#: (``1 - (1 + x) e^-x = 1 - 1e-3`` at ``x = b t / 2 = 9.23``).
RETURN_SETTLED_BT = 2 * 9.23
_EPS = 1e-12


def describe_sections(motion: LearnedMotion) -> str:
    """One line for people: the sections with their times, and the loop's clock or that there is none.

    ``"intro 0.0-7.6 s, loop 7.6-13.1 s, outro 13.1-20.0 s; the loop waves at 1.18 Hz"``.
    """
    spans = ", ".join(f"{s.name} {s.start:.1f}-{s.end:.1f} s" for s in motion.sections)
    if not motion.has_loop:
        return f"{spans}; no loop (a discrete motion: it plays once)"
    return f"{spans}; the loop waves at {motion.omega / TWO_PI:.2f} Hz"


class SectionClock:
    """Section state of one player.

    Parameters
    ----------
    loop : bool
        The player loops: a motion with a loop section holds it until
        :meth:`finish`; one without restarts at its end.
    """

    def __init__(self, loop: bool) -> None:
        self.loop = bool(loop)
        self.hold_requested = False
        self.finishing = False
        self.install(None)

    def install(self, motion: LearnedMotion | None) -> None:
        """A new motion starts at its time 0 (requests to hold or finish carry over)."""
        self.motion = motion
        self.hold: tuple[str, float] | None = None   # ("loop" | "return", motion time it ends)
        self.loop_passed = False                      # the loop was let go this pass
        # a held loop waits at its end (an open loop: where its posture was last the loop's)
        self.loop_point = None if motion is None else hold_point(motion)

    # --- requests --------------------------------------------------------------
    def request_hold(self, on: bool) -> None:
        self.hold_requested = bool(on)
        if on:
            self.finishing = False

    def finish(self, tau: float, omega: float) -> None:
        """Let go: a held loop ends where the clock next has the loop end's phase."""
        self.hold_requested = False
        self.finishing = True
        if self.holding:
            self.hold = ("loop", phase_match(self.loop_point, tau, omega))

    def wants_hold(self) -> bool:
        return not self.finishing and (self.hold_requested or self.loop)

    def wants_restart(self) -> bool:
        """At the end: a looping motion without a loop section starts again."""
        return self.loop and not self.finishing and self.loop_point is None

    # --- reading -----------------------------------------------------------------
    @property
    def holding(self) -> bool:
        return self.hold is not None and self.hold[0] == "loop"

    def section(self, tau: float, ended: bool) -> str:
        """``intro``, ``loop``, ``outro``, ``return`` or ``end`` at motion time ``tau``."""
        if ended:
            return "end"
        if self.hold is not None:
            return self.hold[0]
        m = self.motion
        if m is None or m.loop_start is None or tau < m.loop_start:
            return "intro"
        if m.loop_end is None or tau < m.loop_end:
            return "loop"
        return "outro"

    def next_boundary(self, tau: float, next_event: float, duration: float, ended: bool) -> tuple[float, str]:
        """The next motion time something happens: ``(time, "event" | "hold" | "release" | "end" | "none")``.

        Parameters
        ----------
        tau : float
            Motion time now.
        next_event : float
            Time of the next schedule knot (``inf`` when none is left).
        duration : float
        ended : bool
        """
        if self.hold is not None:
            return self.hold[1], "release"
        best, kind = (next_event, "event") if np.isfinite(next_event) else (np.inf, "none")
        point = self.loop_point
        if (point is not None and not self.loop_passed and self.wants_hold() and tau <= point + _EPS
                and point <= best + _EPS):
            best, kind = point, "hold"   # before a knot at the same time: that knot belongs to the outro
        if not ended and duration < best - _EPS:
            best, kind = duration, "end"
        return best, kind

    # --- transitions ---------------------------------------------------------------
    def enter_hold(self, tau: float, omega: float) -> None:
        """The loop's hold point is reached: wait there (until :meth:`finish` if it is not requested yet)."""
        self.hold = ("loop", phase_match(self.loop_point, tau, omega) if self.finishing else np.inf)

    def release(self) -> str:
        """A hold ends: returns what it was (``loop`` or ``return``)."""
        what = self.hold[0]
        self.hold = None
        if what == "loop":
            self.loop_passed = True
        return what

    def restarted(self, settle_time: float | None) -> None:
        """The motion went back to its start; the schedule waits ``settle_time`` (None: not at all)."""
        self.loop_passed = False
        if settle_time is not None:
            self.hold = ("return", float(settle_time))


def phase_match(point: float, tau: float, omega: float) -> float:
    """The first motion time >= ``tau`` at which a clock of ``omega`` has the phase it had at ``point``."""
    period = TWO_PI / omega
    k = np.ceil((tau - point) / period - 1e-9)
    return float(point + max(k, 0.0) * period)


def return_stiffness(gap_deg: np.ndarray, b: np.ndarray, max_speed_dps: np.ndarray) -> tuple[np.ndarray, float | None]:
    """Per-joint stiffness of a return of ``gap_deg`` whose peak speed stays under the limit.

    A critically damped step of size D and stiffness b, from rest, peaks at
    ``D b / (2 e)``; the stiffness is lowered where that would pass
    :data:`RETURN_SPEED_SHARE` of ``max_speed_dps``.

    Parameters
    ----------
    gap_deg, b, max_speed_dps : ndarray, shape (J,)

    Returns
    -------
    (ndarray, float or None)
        The stiffness per joint, and the time the return needs to settle (None
        when no joint had to be slowed).
    """
    limit = 2.0 * np.e * RETURN_SPEED_SHARE * max_speed_dps / np.maximum(np.abs(gap_deg), 1e-9)
    out = np.minimum(b, limit)
    if np.all(out >= b):
        return b, None
    return out, float(RETURN_SETTLED_BT / out.min())
