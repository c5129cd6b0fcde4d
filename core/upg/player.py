"""On-line stepper for playback: ``MotionPlayer.step(dt) -> joint targets``.

The player integrates the same dynamics as :mod:`core.upg.rollout`, but step by
step, with live modulation and perturbation, for every joint and oscillator at
once in flat ``(J,)`` and ``(J, M)`` arrays. Everything runs in *motion time*
``tau``: a wall-clock tick of ``dt`` advances it by ``integral of tempo dt``, so
tempo scales the clock, the schedules and every rate alike (the output at
tempo ``k`` is the tempo-1 output at ``k t``). Ticks are split at schedule knots
so goal and amplitude switches land exactly where the model puts them.

How each modulation is kept from making the output jump (rates in 1/s):

* ``set_tempo``: the tempo itself follows a first-order filter of rate
  :data:`TEMPO_RATE` (wall time), integrated exactly over each tick.
* ``set_amplitude``: scales the amplitude *targets*; the oscillators' own
  smoothing does the rest (``rho`` at rate ``c``, then ``r`` at rate ``a``).
* ``set_offset``: shifts every goal of the discrete part, which is critically
  damped (rate ``b/2``, no overshoot from rest).
* ``set_motion``/``goto``: the discrete state carries on towards the new goals;
  the old oscillators fade out (amplitude target 0) while the new ones fade in
  from radius 0.

Clock and sections: the clock phase is ``omega * tau``. A motion with a loop
section (:attr:`LearnedMotion.loop_start`, ``loop_end``) plays its intro, then
its loop; while the loop is *held* (:meth:`MotionPlayer.hold_loop`, and always
for ``loop=True``) the schedule stops at the loop's end (an open loop: before
its final lowering, :func:`core.upg.held.hold_point`), each joint holds the
loop's posture and the oscillators run on at the loop's amplitude (no wider
than its last cycle, :func:`core.upg.held.held_cycle_trim`), a limit cycle, for
as long as it is held. On release (:meth:`MotionPlayer.finish`) the player waits for the clock
to come round to the phase it had at the hold point (at most one period), moves
motion time back by those whole periods (every oscillator runs at an integer
harmonic of the clock, so no phase moves) and plays the outro as demonstrated.

A looping motion without a loop section restarts at its end: the goals go back
to the first ones with a stiffness lowered per joint so that the return's peak
speed stays under ``max_speed_dps`` (a critically damped step of size D and
stiffness b peaks at ``D b / (2 e)``), the schedule waits at its start until
the return has settled, then replays. Oscillators keep their phase across any
jump of motion time: the jump shows up as a phase error that the coupling
(gain ``kappa``, default the joint's ``a``) removes smoothly. Without looping the
motion *ends* at its duration: the last goal holds and the rhythm fades out.

What happens at a section's boundary (a knot, the hold point, a release, the end) is
:class:`core.upg.player_sections.SectionEvents`, which this player extends.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from core.upg.discrete import mean_h4, saturated_transition, transition
from core.upg.held import held_cycle_trim
from core.upg.hopf import TWO_PI, cascade_gain, wrap_angle
from core.upg.model import LearnedMotion
from core.upg.network import build_layout, rest_vector
from core.upg.rollout import ramp_fixed_point
from core.upg.player_sections import SectionEvents, tan_half
from core.upg.sections import SectionClock

TEMPO_RATE = 4.0  # 1/s: a tempo change settles to 2% in about one second
# soft start counted as finished once 1 - h^4 < 1e-12 (4 (1 - h) < 1e-12)
_U_SATURATED = 2.5e-13
# an oscillator below this radius and amplitude (degrees) has faded out (servo resolution ~0.3 deg)
_FADED = 1e-6
_CACHE_SIZE = 64
class MotionPlayer(SectionEvents):
    """Plays a :class:`LearnedMotion` tick by tick.

    Parameters
    ----------
    motion : LearnedMotion
    joint_names : sequence of str, optional
        Output order (default ``motion.joint_names``); joints the motion does
        not model hold their rest pose.
    loop : bool
        Restart at the end (True) or end there (False).
    rest : float, sequence or mapping name -> degrees, optional
        Rest pose of the output joints (default 0).
    coupling : float, optional
        Phase-locking gain ``kappa`` (1/s); default each joint's radial gain ``a``.
    max_speed_dps : float, sequence or mapping name -> deg/s, optional
        Speed a looping motion's return to its start keeps under (the robot's
        joint speed limits); default: no bound on the return.
    """

    def __init__(self, motion: LearnedMotion, joint_names: Sequence[str] | None = None, loop: bool = True,
                 rest: float | Sequence[float] | Mapping[str, float] | None = None,
                 coupling: float | None = None,
                 max_speed_dps: float | Sequence[float] | Mapping[str, float] | None = None) -> None:
        self._names = tuple(motion.joint_names if joint_names is None else joint_names)
        if len(set(self._names)) != len(self._names):
            raise ValueError("joint_names must be unique")
        if coupling is not None and not coupling > 0:
            raise ValueError(f"coupling must be positive, got {coupling!r}")
        self._rest = rest_vector(self._names, rest)
        self._loop = bool(loop)
        self._coupling = coupling
        self._max_speed = None if max_speed_dps is None else rest_vector(self._names, max_speed_dps)
        if self._max_speed is not None and not np.all(self._max_speed > 0):
            raise ValueError("max_speed_dps must be positive")
        self._sections = SectionClock(self._loop)
        self._start_motion = motion
        self.reset()

    # --- state ---------------------------------------------------------------
    # Internally states are kept *relative to their targets* (fewest array operations
    # per tick): e = y - goal, dr = r - A, drho = rho - A, and the phase error delta
    # as q = tan(delta/2), whose exact step is a plain multiplication.
    def reset(self) -> None:
        """Start the motion given at construction again from its initial state, modulations cleared."""
        lay = build_layout(self._start_motion, self._names, self._rest)
        n_joints = len(self._names)
        self._e = np.zeros(n_joints)
        self._goal = lay.y0.copy()  # so that y = y0 until the first goal is installed
        self._rate = np.zeros(n_joints)
        self._ramping = False
        self._held_rate = None      # a goal ramp paused by the loop's hold (resumed on release)
        self._held_sched = None     # the schedule's goals when the hold began (restored on release)
        self._v = np.zeros(n_joints)
        self._u = np.where(lay.modelled, 1.0, 0.0)  # 1 - h: soft start for modelled joints
        self._offset = np.zeros(n_joints)
        self._amp_scale = 1.0
        self._tempo = self._tempo_target = 1.0
        self._cache: dict[float, tuple] = {}
        shape = lay.amp_table[0].shape
        self._omega_col, self._phase0 = np.zeros(shape), np.zeros(shape)
        self._q = np.zeros(shape)  # locked at the clock's phase ...
        self._amp_sched = np.zeros(shape)
        self._amp_target = np.zeros(shape)
        self._dr, self._drho = np.zeros(shape), np.zeros(shape)
        start = lay.amp_table[0]  # ... and on the limit cycle
        self._n_fading = 0
        self._motion = self._start_motion
        self._install(lay, 0, start, start)

    def _install(self, lay, n_osc_before: int, radius: np.ndarray, rho: np.ndarray) -> None:
        """Take ``lay``'s parameters and schedule (its oscillators are the last columns)."""
        self._lay = lay
        self._events = lay.event_times.tolist()
        self._b, self._d = lay.b, lay.d
        self._a, self._c = lay.a, lay.c
        self._kappa = lay.a if self._coupling is None else np.full_like(lay.a, self._coupling)
        self._omega_col[:, n_osc_before:] = lay.angular_freq
        self._phase0[:, n_osc_before:] = lay.phase
        self._osc_count = np.count_nonzero(lay.angular_freq, axis=1)
        self._saturated = bool(self._u.max() < _U_SATURATED)
        self._cache.clear()
        self._tau = 0.0
        self._ended = False
        self._b_motion = self._b
        self._sections.install(self._motion)
        self._hold_shift, self._hold_gain = held_cycle_trim(self._motion, self._names, self._sections.loop_point)
        self._amp_gain = np.ones((len(self._names), 1))  # per joint, on the amplitudes while a loop is held
        self._held_rate = self._held_sched = None
        self._apply_event(0)
        self._dr = radius - self._amp_target
        self._drho = rho - self._amp_target
        self._next_event = 1
        self._relock()

    def _relock(self) -> None:
        self._q_bound = float(np.abs(self._q).max()) if self._q.size else 0.0
        self._unlocked = self._q_bound > 0.0

    def _set_goal(self, goal: np.ndarray) -> None:
        self._e += self._goal - goal
        self._goal = goal

    def _set_amp_target(self, target: np.ndarray) -> None:
        change = self._amp_target - target
        self._dr += change
        self._drho += change
        self._amp_target = target

    # --- public controls -----------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def motion(self) -> LearnedMotion:
        """The motion being played."""
        return self._motion

    @property
    def time(self) -> float:
        """Motion time (s) since the start or the last loop; it runs on after a non-looping end."""
        return self._tau

    @property
    def phase(self) -> float:
        """Clock phase ``omega * time`` wrapped to ``[0, 2 pi)``."""
        return float((self._lay.omega * self._tau) % TWO_PI)

    @property
    def finished(self) -> bool:
        """True once a non-looping motion has reached its duration."""
        return self._ended

    @property
    def tempo(self) -> float:
        """Current (smoothed) tempo."""
        return self._tempo

    def set_tempo(self, k: float, smooth: bool = True) -> None:
        """Target tempo ``k > 0``, reached through a first-order filter of rate :data:`TEMPO_RATE`.

        ``smooth=False`` switches at once: the output stays continuous either way
        (tempo is a rate), only its slope changes abruptly.
        """
        if not (np.isfinite(k) and k > 0):
            raise ValueError(f"tempo must be positive, got {k!r}")
        self._tempo_target = float(k)
        if not smooth:
            self._tempo = float(k)

    def set_amplitude(self, k: float) -> None:
        """Scale every amplitude target by ``k >= 0`` (smoothed by the oscillators' rates c and a)."""
        if not (np.isfinite(k) and k >= 0):
            raise ValueError(f"amplitude scale must be >= 0, got {k!r}")
        self._amp_scale = float(k)
        self._set_amp_target(self._amp_scale * self._amp_gain * self._amp_sched)

    def set_offset(self, offset: float | Sequence[float]) -> None:
        """Add ``offset`` degrees to every goal (smoothed by the discrete part).

        One per joint, or a scalar for every joint the motion moves
        (:meth:`LearnedMotion.moving_joint_names`): a joint it does not model holds its rest pose,
        and one it holds still (a standing robot's legs, which a learner models as constant goals)
        keeps its pose; a scalar moved both (a Bioloid's knees to 30 degrees under an arms-only wave).
        """
        arr = np.asarray(offset, dtype=np.float64)
        if arr.ndim == 0:
            moving = set(self._motion.moving_joint_names())
            arr = np.array([float(arr) if n in moving else 0.0 for n in self._names])
        if arr.shape != (len(self._names),) or not np.all(np.isfinite(arr)):
            raise ValueError(f"offset must be a finite scalar or one value per joint ({len(self._names)})")
        self._offset = arr.copy()
        self._set_goal(self._goal_sched + self._offset)

    def oscillator_state(self, joint: str | int, oscillator: int = 0) -> tuple[float, float, float]:
        """``(r, rho, delta)`` of one oscillator: radius, smoothed amplitude (deg), phase error (rad)."""
        j, col = self._column(joint, oscillator)
        return (float(self._amp_target[j, col] + self._dr[j, col]), float(self._amp_target[j, col] + self._drho[j, col]),
                float(2.0 * np.arctan(self._q[j, col])))

    def _column(self, joint: str | int, oscillator: int) -> tuple[int, int]:
        if isinstance(joint, str):
            if joint not in self._names:
                raise KeyError(f"player has no joint {joint!r}")
            j = self._names.index(joint)
        else:
            j = int(joint)
            if not 0 <= j < len(self._names):
                raise IndexError(f"joint index {joint!r} out of range (0..{len(self._names) - 1})")
        if not 0 <= oscillator < self._osc_count[j]:
            raise IndexError(f"joint {self._names[j]!r} has {self._osc_count[j]} oscillators, no {oscillator}")
        return j, self._n_fading + oscillator

    def kick(self, joint: str | int, dx: float, dz: float, oscillator: int = 0) -> None:
        """Perturb oscillator ``oscillator`` of ``joint``: add ``(dx, dz)`` to its ``(x - y, z)`` state.

        The output moves by ``dx`` at once (that is the perturbation); the radius
        then relaxes at rate ``a`` and the phase re-locks at rate ``kappa``.
        """
        j, col = self._column(joint, oscillator)
        radius = self._amp_target[j, col] + self._dr[j, col]
        psi = self._omega_col[j, col] * self._tau + self._phase0[j, col]
        theta = psi + 2.0 * np.arctan(self._q[j, col])
        x = radius * np.cos(theta) + dx
        z = radius * np.sin(theta) + dz
        self._dr[j, col] = np.hypot(x, z) - self._amp_target[j, col]
        self._q[j, col] = tan_half(wrap_angle(np.arctan2(z, x) - psi))
        self._relock()

    def set_motion(self, motion: LearnedMotion) -> None:
        """Switch to ``motion`` smoothly, starting at its time 0.

        The discrete state (output, velocity) carries on towards the new goals
        (the new ``y0`` is not used); the current oscillators fade out at their
        rate ``c`` while the new ones fade in from radius 0 at the new ``c``.
        """
        lay = build_layout(motion, self._names, self._rest)
        radius, rho = self._amp_target + self._dr, self._amp_target + self._drho
        # faders keep their phase: fold the clock into their offset
        self._phase0 += self._omega_col * self._tau
        keep = np.flatnonzero((radius.max(axis=0, initial=0.0) > _FADED) | (rho.max(axis=0, initial=0.0) > _FADED))
        blank = np.zeros((len(self._names), lay.n_oscillators))
        self._omega_col = np.hstack([self._omega_col[:, keep], blank])
        self._phase0 = np.hstack([self._phase0[:, keep], blank])
        self._q = np.hstack([self._q[:, keep], blank])
        self._amp_sched = np.zeros_like(self._q)
        self._amp_target = np.zeros_like(self._q)
        self._dr, self._drho = np.zeros_like(self._q), np.zeros_like(self._q)  # set by _install
        self._n_fading = keep.size
        self._motion = motion
        self._install(lay, keep.size, np.hstack([radius[:, keep], blank]), np.hstack([rho[:, keep], blank]))

    goto = set_motion

    # --- stepping ------------------------------------------------------------
    def step(self, dt: float) -> np.ndarray:
        """Advance ``dt`` seconds of wall time; returns the joint targets (degrees), shape (J,)."""
        if not dt >= 0:
            raise ValueError(f"dt must be >= 0, got {dt!r}")
        k0, k1 = self._tempo, self._tempo_target
        if k0 != k1:  # exact integral of the first-order tempo filter over the tick
            decay = np.exp(-TEMPO_RATE * dt)
            remaining = k1 * dt + (k0 - k1) * (1.0 - decay) / TEMPO_RATE
            self._tempo = k1 + (k0 - k1) * decay
            if abs(self._tempo - k1) < 1e-12 * k1:
                self._tempo = k1
        else:
            remaining = k0 * dt
        while remaining > 0.0:
            boundary, kind = self._next_boundary()
            h = min(remaining, boundary - self._tau)
            if h > 0.0:
                self._advance(h)
                self._tau += h
                remaining -= h
            if self._tau >= boundary - 1e-12:
                self._cross(boundary, kind)
        if self._n_fading:
            self._drop_faded()
        return self.output()

    def output(self) -> np.ndarray:
        """Current joint targets (degrees), shape (J,)."""
        y = self._goal + self._e
        if self._dr.shape[1] == 0:
            return y
        theta = self._omega_col * self._tau
        theta += self._phase0
        if self._unlocked:
            theta += 2.0 * np.arctan(self._q)
        np.cos(theta, out=theta)
        theta *= self._amp_target + self._dr
        return y + theta.sum(axis=1)

    def _coefficients(self, h: float) -> tuple:
        coef = self._cache.get(h)
        if coef is None:
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.clear()
            coef = (saturated_transition(self._b, h), np.exp(-self._c * h), np.exp(-self._a * h),
                    cascade_gain(self._a, self._c, h), np.exp(-self._kappa * h), float(np.exp(-self._kappa.min() * h)))
            self._cache[h] = coef
        return coef

    def _advance(self, h: float) -> None:
        """Integrate all joints and oscillators over ``h`` seconds of motion time (exact per step)."""
        f_sat, decay_c, decay_a, gain, decay_k, slowest_k = self._coefficients(h)
        s_mean = 1.0
        if self._saturated:
            f11, f12, f21, f22 = f_sat
        else:
            s_mean = mean_h4(self._u, self._d, h)
            f11, f12, f21, f22 = transition(s_mean, self._b, h)
            self._u = self._u * np.exp(-self._d * h)
            self._saturated = bool(self._u.max() < _U_SATURATED)
        e, v = self._e, self._v
        if self._ramping:
            # the goal moves linearly over the step: exact about the lag behind it (rollout.ramp_fixed_point)
            rate = self._rate
            e_star, v_star, exact = ramp_fixed_point(rate, np.broadcast_to(s_mean, rate.shape), self._b)
            de, dv = e - e_star, v - v_star
            self._e = np.where(exact, e_star + f11 * de + f12 * dv, f11 * e + f12 * v - rate * h)
            self._v = np.where(exact, v_star + f21 * de + f22 * dv, f21 * e + f22 * v)
            self._goal = self._goal + rate * h
            self._goal_sched = self._goal_sched + rate * h
        else:
            self._e = f11 * e + f12 * v
            self._v = f21 * e + f22 * v
        dr = self._dr
        dr *= decay_a
        dr += self._drho * gain
        self._drho *= decay_c
        if self._unlocked:
            self._q *= decay_k  # exact: tan(delta/2) decays as exp(-kappa t)
            self._q_bound *= slowest_k
            if self._q_bound < 1e-12:
                self._q[:] = 0.0
                self._unlocked = False

    def _apply_event(self, index: int) -> None:
        self._goal_sched = self._lay.goal_table[index].copy()
        self._set_goal(self._goal_sched + self._offset)
        self._rate = self._lay.rate_table[index]
        self._ramping = bool(np.any(self._rate != 0.0))
        self._amp_sched[:, self._n_fading:] = self._lay.amp_table[index]
        self._set_amp_target(self._amp_scale * self._amp_gain * self._amp_sched)

    def _drop_faded(self) -> None:
        """Forget fading oscillators once they are all below the fade threshold."""
        nf = self._n_fading
        target = self._amp_target[:, :nf]
        if np.abs(target + self._dr[:, :nf]).max() >= _FADED or np.abs(target + self._drho[:, :nf]).max() >= _FADED:
            return
        for name in ("_dr", "_drho", "_q", "_omega_col", "_phase0", "_amp_sched", "_amp_target"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[:, nf:]))
        self._n_fading = 0
