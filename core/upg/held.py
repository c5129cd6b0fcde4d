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


#: Closer than this to the loop's posture is the same posture: the learners' resolution floor
#: (``core.optim.goals.RESOLUTION_DEG`` and ``RESOLUTION_SHARE``; an AX-12A resolves 0.29 degrees).
AT_POSTURE_DEG = 0.5
AT_POSTURE_SHARE = 0.015


def _discrete_paths(motion: LearnedMotion, times: np.ndarray) -> np.ndarray:
    """Each joint's discrete part at ``times``, shape (n_joints, n)."""
    from core.upg.rollout import discrete_batch

    out = np.empty((len(motion.joints), times.size))
    for j, joint in enumerate(motion.joints):
        disc = joint.discrete
        out[j] = discrete_batch(np.array([disc.y0]), disc.goal_times, disc.goals[None, :], np.array([disc.b]),
                                np.array([disc.d]), times, motion.dt,
                                ramps=disc.ramps if disc.has_ramps else None)[0]
    return out


def loop_postures(motion: LearnedMotion) -> np.ndarray:
    """Each joint's posture in the loop: the discrete part's median over it, shape (n_joints,).

    The posture the loop kept for most of its length: a raise at its start or a
    lowering at its end (an open loop runs over the final lowering) moves it not.
    """
    if motion.loop_start is None:
        raise ValueError("the motion has no loop")
    end = float(motion.duration if motion.loop_end is None else motion.loop_end)
    times = np.linspace(min(float(motion.loop_start), end), end, 257)
    return np.median(_discrete_paths(motion, times), axis=1)


def hold_point(motion: LearnedMotion) -> float | None:
    """Motion time at which a held loop starts to wait (None without a loop).

    A closed loop waits at its end. An open loop lasts to the motion's end, and
    there the posture may be a lowering's (the loop ran over it): it waits at the
    last time, after its first clock period, at which every joint was still at its
    loop posture (:func:`loop_postures`, within :data:`AT_POSTURE_DEG` or
    :data:`AT_POSTURE_SHARE` of the joint's travel), so that Hold waves on where
    the performer waved and Finish plays the lowering as demonstrated. With no
    such time, the time closest to it (the latest of equals), or the motion's end.
    """
    if motion.loop_start is None:
        return None
    end = float(motion.duration)
    if motion.loop_end is not None:
        return float(motion.loop_end)
    first = min(float(motion.loop_start) + TWO_PI / float(motion.omega), end)
    if end - first <= _EPS:
        return end
    times = np.linspace(first, end, max(129, int(np.ceil((end - first) / 0.01)) + 1))
    paths = _discrete_paths(motion, times)
    whole = _discrete_paths(motion, np.linspace(0.0, end, 257))
    tol = np.maximum(AT_POSTURE_DEG, AT_POSTURE_SHARE * np.ptp(whole, axis=1))
    away = (np.abs(paths - loop_postures(motion)[:, None]) / tol[:, None]).max(axis=0)   # (n,)
    at = np.flatnonzero(away <= 1.0)
    if at.size:
        return float(times[at[-1]])
    return float(times[np.flatnonzero(away <= away.min() + 1e-9)[-1]])


def held_cycle_trim(motion: LearnedMotion, names, point: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per output joint: the posture a held loop swings about, and how much of its swing it keeps.

    A held loop goes on as the loop's steady part went. Where the goals still
    change inside the loop (a lowering fitted inside an open loop, a circle
    drawn once and a half, a goal that shapes the wave), goals held at the
    hold point and oscillators at the loop's amplitude are not that:

    * the posture at the hold point (:func:`hold_point`) may be a
      transition's: after a wave then a lowering inside an open loop the arm
      was held lowered and waved there (a Bandai wave: held 60 % of the
      joint's range below where it waved). The held posture is the loop's
      (:func:`loop_postures`), the posture it kept for most of it;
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
    point : float, optional
        The motion's :func:`hold_point`, where the caller has it.

    Returns
    -------
    shift : ndarray, shape (J,)
        Degrees to add to the posture at the hold point (zeros without a loop).
    gain : ndarray, shape (J,)
        Factor in (0, 1] on each joint's held amplitudes.
    """
    from core.upg.rollout import rhythmic_batch, rollout_motion

    names = list(names)
    shift, gain = np.zeros(len(names)), np.ones(len(names))
    if motion.loop_start is None:
        return shift, gain
    point = hold_point(motion) if point is None else float(point)
    period = TWO_PI / float(motion.omega)
    at_point = _discrete_paths(motion, np.array([point]))[:, 0]
    posture = loop_postures(motion)
    played = rollout_motion(motion, np.linspace(max(0.0, point - period), point, 129))
    cycle = np.linspace(0.0, period, 256, endpoint=False)
    omega = np.array([float(motion.omega)])
    for j, joint in enumerate(motion.joints):
        if joint.name not in names:
            continue
        k = names.index(joint.name)
        shift[k] = float(posture[j] - at_point[j])
        rhy = joint.rhythmic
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


def held_output(motion: LearnedMotion, times: np.ndarray, max_speed_dps=None) -> np.ndarray:
    """The motion played by :class:`~core.upg.player.MotionPlayer` with its loop held, at ``times``.

    Parameters
    ----------
    motion : LearnedMotion
    times : ndarray, shape (n,)
        Evenly spaced motion times from 0 (the player steps by their spacing; its
        integration is exact per step, so the spacing changes no sample).
    max_speed_dps : float, sequence or dict name -> deg/s, optional
        The player's speed limits (the engine gives the robot's; a dict may name
        joints the motion does not have): they bound the step to the held posture.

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
        if isinstance(max_speed_dps, dict):   # a robot's limits: those of the motion's joints
            max_speed_dps = {n: v for n, v in max_speed_dps.items() if n in motion.joint_names}
        player = MotionPlayer(motion, loop=False, max_speed_dps=max_speed_dps)
        player.hold_loop(True)
        for k in range(1, times.size):
            out[k] = player.step(dt)
    return out
