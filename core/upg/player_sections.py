"""What :class:`core.upg.player.MotionPlayer` does at its sections' boundaries.

The player's stepping (:mod:`core.upg.player`) integrates the dynamics between
boundaries; this mixin holds the section controls (hold, finish) and what
happens when a tick reaches a boundary: a schedule knot, the loop's hold
point, the end of a hold (release), or the motion's end (a restart for a
looping motion without a loop, else the end). It works on the player's own
state (the arrays :meth:`MotionPlayer.reset` creates), so it is not used alone;
it is a separate file because it is a separate idea: the section logic, which
changes with what sustain must do, apart from the integrator, which changes
with the equations.
"""

from __future__ import annotations

import numpy as np

from core.upg.hopf import wrap_angle
from core.upg.sections import return_stiffness

# A phase error of exactly pi is the lock's unstable equilibrium (any continuous phase
# law on a circle has one): tan(delta/2) is capped so such a state still escapes,
# in about ln(1e6)/kappa = 14/kappa seconds.
_Q_LIMIT = 1e6


def tan_half(delta: np.ndarray) -> np.ndarray:
    """``tan(delta/2)`` capped at :data:`_Q_LIMIT` (``delta`` in ``[-pi, pi)``)."""
    return np.clip(np.tan(0.5 * delta), -_Q_LIMIT, _Q_LIMIT)


class SectionEvents:
    """Section controls and boundary crossings of :class:`core.upg.player.MotionPlayer` (a mixin)."""

    @property
    def has_loop(self) -> bool:
        """The motion being played has a loop section that can be held."""
        return self._sections.loop_point is not None

    @property
    def holding(self) -> bool:
        """The loop is being held (the schedule waits at its hold point, the oscillators run on)."""
        return self._sections.holding

    @property
    def section(self) -> str:
        """``intro``, ``loop``, ``outro``, ``return`` (a looping motion going back to its start) or ``end``."""
        return self._sections.section(self._tau, self._ended)

    def hold_loop(self, on: bool = True) -> None:
        """Hold the loop when it is reached (``on``), or let it go on into the outro (same as :meth:`finish`).

        For ``loop=True`` the loop is always held until :meth:`finish`.
        """
        if on:
            self._sections.request_hold(True)
        else:
            self.finish()

    def finish(self) -> None:
        """Stop holding or repeating: end the loop at its demonstrated phase, play the outro, end.

        A motion without a loop plays to its end and ends (no more repeats).
        """
        self._sections.finish(self._tau, self._lay.omega)

    def _bound_step(self) -> None:
        """The step to a held posture, or back to the schedule's goals, keeps under the speed limit.

        Such a step is the player's, not the demonstration's (a lowering done inside the loop is
        undone while it is held and done again on release): a critically damped step of D at the
        motion's stiffness peaks at D b / (2 e), which for a whole arm's lowering passes an AX-12's
        speed. The stiffness is lowered per joint as for a looping motion's return (with
        ``max_speed_dps``; without it the step is the motion's own), until the next knot.
        """
        if self._max_speed is None:
            return
        b, settle = return_stiffness(self._e, self._b_motion, self._max_speed)
        if settle is not None or self._b is not self._b_motion:
            self._b = b if settle is not None else self._b_motion
            self._cache.clear()

    def _set_held_gain(self, gain: np.ndarray) -> None:
        """Per-joint factor on the amplitudes (J, 1); the oscillators' rates smooth the change."""
        self._amp_gain = gain
        self._set_amp_target(self._amp_scale * self._amp_gain * self._amp_sched)

    def _next_boundary(self) -> tuple[float, str]:
        events = self._events
        nxt = events[self._next_event] if self._next_event < len(events) else np.inf
        return self._sections.next_boundary(self._tau, nxt, self._lay.duration, self._ended)

    def _cross(self, boundary: float, kind: str) -> None:
        """Reached a schedule knot, the loop's hold point, the end of a hold, or the end of the motion."""
        sec = self._sections
        if kind == "event":
            self._tau = boundary
            if self._b is not self._b_motion and self._sections.hold is None:
                # a step bounded at the hold's start or end has had its time: the motion's own stiffness
                self._b = self._b_motion
                self._cache.clear()
            self._apply_event(self._next_event)
            self._next_event += 1
        elif kind == "hold":
            self._tau = boundary
            sec.enter_hold(boundary, self._lay.omega)
            # The schedule stops while the loop is held: a goal ramp under way (one that ends after
            # the loop's end) pauses with it. Left running, its goal moved on at its rate for as long
            # as the hold lasted (a shoulder's goal reached 4660 degrees after 10 s held).
            self._held_rate, self._rate, self._ramping = self._rate, np.zeros_like(self._rate), False
            # ... and each joint holds a posture, not the goal in force at the loop's end: that may
            # lie past the demonstrated range (a goal may aim beyond the posture it drives to, so that
            # the lag reaches it in time), and held for ever the joint would settle on it. The posture
            # is the loop's steady one, its swing no wider than its last cycle (held_cycle_trim).
            self._held_sched = self._goal_sched
            posture = self._goal + self._e + self._hold_shift
            self._goal_sched = posture - self._offset
            self._set_goal(posture)
            self._set_held_gain(self._hold_gain[:, None])
            self._bound_step()
        elif kind == "release":
            if sec.release() == "loop":
                # whole periods back: with integer harmonics no oscillator's phase moves
                self._rebase(self._tau - sec.loop_point)
                self._tau = sec.loop_point
                if self._held_rate is not None:
                    self._rate, self._held_rate = self._held_rate, None
                    self._ramping = bool(np.any(self._rate != 0.0))
                if self._held_sched is not None:
                    self._goal_sched, self._held_sched = self._held_sched, None
                    self._set_goal(self._goal_sched + self._offset)
                self._set_held_gain(np.ones_like(self._amp_gain))
                self._bound_step()
            else:  # the return to the start has settled: replay from the start
                self._rebase(self._tau)
                self._tau = 0.0
                self._b = self._b_motion
                self._cache.clear()
        elif kind == "end":
            self._tau = self._lay.duration
            if sec.wants_restart():
                self._restart()
            else:
                self._ended = True
                self._amp_sched[:] = 0.0
                self._set_amp_target(np.zeros_like(self._amp_sched))

    def _rebase(self, delta: float) -> None:
        """Motion time jumps back by ``delta``: every oscillator keeps its phase.

        The motion's own oscillators see it as a phase error against the clock
        (re-locked by the coupling; none for whole periods of integer
        harmonics), fading ones fold it into their offset.
        """
        if delta == 0.0:
            return
        jump = self._omega_col * delta
        nf = self._n_fading
        self._phase0[:, :nf] += jump[:, :nf]
        delta_phase = wrap_angle(2.0 * np.arctan(self._q[:, nf:]) + jump[:, nf:])
        self._q[:, nf:] = tan_half(delta_phase)
        self._relock()

    def _restart(self) -> None:
        """A looping motion without a loop section goes back to its start within the speed limit."""
        self._rebase(self._tau)
        self._tau = 0.0
        self._apply_event(0)
        self._next_event = 1
        settle = None
        if self._max_speed is not None:
            b, settle = return_stiffness(self._e, self._b_motion, self._max_speed)
            if settle is not None:
                self._b = b
                self._cache.clear()
        self._sections.restarted(settle)
