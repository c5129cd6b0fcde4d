"""What a held loop plays: the posture it holds, the swing it keeps, and its output over time.

:func:`held_cycle_trim` is what :class:`core.upg.player.MotionPlayer` applies
when a loop's hold begins; :func:`held_output` samples the player itself with
the loop held (what ``play --sustain``, the control room's Hold and the
``held beyond`` benchmark column play), for the motion timeline's continuation.
"""

from __future__ import annotations

import numpy as np

from core.upg.hopf import TWO_PI
from core.upg.model import LearnedMotion

_EPS = 1e-12


def held_cycle_trim(motion: LearnedMotion, names) -> tuple[np.ndarray, np.ndarray]:
    """Per output joint: the posture a held loop swings about, and how much of its swing it keeps.

    A held loop goes on as the loop's steady part went. Where the goals still
    change inside the loop (a lowering fitted inside an open loop, a circle
    drawn once and a half, a goal that shapes the wave), goals held at the
    hold point and oscillators at the loop's amplitude are not that:

    * the posture at the hold point may be a transition's: after a wave then
      a lowering inside an open loop the arm was held lowered and waved
      there (a Bandai wave: held 60 % of the joint's range below where it
      waved). The held posture is the discrete part's median over the loop,
      the posture it kept for most of it;
    * the oscillators alone may swing wider than the motion did, the goals
      cancelling part of them (a shoulder held swinging 3..71 degrees after a
      demonstration within 17..61). The held amplitudes are scaled so the
      held swing is no wider than the motion's over its last clock period
      before the hold point (never widened).

    Parameters
    ----------
    motion : LearnedMotion
    names : sequence of str, length J
        Output joints; joints the motion does not model get (0, 1).

    Returns
    -------
    shift : ndarray, shape (J,)
        Degrees to add to the posture at the hold point (zeros without a loop).
    gain : ndarray, shape (J,)
        Factor in (0, 1] on each joint's held amplitudes.
    """
    from core.upg.rollout import discrete_batch, rhythmic_batch, rollout_motion

    names = list(names)
    shift, gain = np.zeros(len(names)), np.ones(len(names))
    if motion.loop_start is None:
        return shift, gain
    point = float(motion.duration if motion.loop_end is None else motion.loop_end)
    period = TWO_PI / float(motion.omega)
    loop_times = np.linspace(min(float(motion.loop_start), point), point, 257)
    last_times = np.linspace(max(0.0, point - period), point, 129)
    played = rollout_motion(motion, last_times)
    cycle = np.linspace(0.0, period, 256, endpoint=False)
    omega = np.array([float(motion.omega)])
    for j, joint in enumerate(motion.joints):
        if joint.name not in names:
            continue
        k = names.index(joint.name)
        disc, rhy = joint.discrete, joint.rhythmic
        path = discrete_batch(np.array([disc.y0]), disc.goal_times, disc.goals[None, :], np.array([disc.b]),
                              np.array([disc.d]), loop_times, motion.dt,
                              ramps=disc.ramps if disc.has_ramps else None)[0]
        shift[k] = float(np.median(path)) - float(path[-1])
        if rhy.freq_ratio.size == 0:
            continue
        # the amplitudes a hold keeps: the knot in force just before the hold point
        # (a knot at the loop's end belongs to the outro)
        knot = max(int(np.searchsorted(rhy.amp_times, point - 1e-9, side="right")) - 1, 0)
        held = rhythmic_batch(omega, rhy.freq_ratio[None, :], rhy.phase[None, :], np.zeros(1),
                              rhy.amplitudes[None, :, knot:knot + 1], np.array([rhy.a]), np.array([rhy.c]),
                              cycle)[0]
        swing, shown = float(np.ptp(held)), float(np.ptp(played[:, j]))
        if swing > shown > 0.0:
            gain[k] = shown / swing
    return shift, gain


def held_output(motion: LearnedMotion, times: np.ndarray) -> np.ndarray:
    """The motion played by :class:`~core.upg.player.MotionPlayer` with its loop held, at ``times``.

    Parameters
    ----------
    motion : LearnedMotion
    times : ndarray, shape (n,)
        Evenly spaced motion times from 0 (the player steps by their spacing; its
        integration is exact per step, so the spacing changes no sample).

    Returns
    -------
    ndarray, shape (n, n_joints)
        Columns in ``motion.joint_names`` order. A motion without a loop plays once.
    """
    from core.upg.player import MotionPlayer
    from core.upg.rollout import rollout_motion

    times = np.asarray(times, dtype=np.float64)
    out = np.empty((times.size, len(motion.joints)))
    if times.size == 0:
        return out
    out[0] = rollout_motion(motion, times[:1])[0]
    if times.size > 1:
        dt = float(times[1] - times[0])
        if not (dt > 0 and np.allclose(np.diff(times), dt, rtol=1e-6, atol=1e-9) and abs(times[0]) < 1e-12):
            raise ValueError("held_output needs evenly spaced times from 0")
        player = MotionPlayer(motion, loop=False)
        player.hold_loop(True)
        for k in range(1, times.size):
            out[k] = player.step(dt)
    return out
