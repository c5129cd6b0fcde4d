"""A learned motion laid out as flat arrays for the on-line stepper.

:class:`NetworkLayout` maps a :class:`~core.upg.model.LearnedMotion` onto a fixed
list of output joints: per joint the discrete parameters, per (joint,
oscillator) a padded ``(n_joints, M)`` grid of angular frequencies and phase
offsets, and the schedules merged into one table indexed by *event*: row ``e``
holds every joint's goal and every oscillator's amplitude in force from
``event_times[e]`` on. Applying a schedule change is then one array copy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from core.upg.model import LearnedMotion
from core.upg.rollout import goal_path_per_step

# defaults for output joints the motion does not model (they hold their rest pose)
REST_B = 20.0
REST_D = 10.0
REST_A = 10.0
REST_C = 5.0


@dataclass
class NetworkLayout:
    """Flat parameter arrays of one motion on a list of output joints.

    Attributes
    ----------
    joint_names : tuple of str, length J
    modelled : ndarray of bool, shape (J,)
        Whether the motion models the joint (others hold ``rest``).
    y0, b, d : ndarray, shape (J,)
    a, c : ndarray, shape (J, 1)
        Oscillator gains per joint (a column, to broadcast over oscillators).
    angular_freq : ndarray, shape (J, M)
        ``freq_ratio * omega`` (rad/s of motion time); 0 in padding slots.
    phase : ndarray, shape (J, M)
    event_times : ndarray, shape (E,)
        Motion times of the schedule rows, ``event_times[0] == 0``.
    goal_table : ndarray, shape (E, J)
        The goal at each event (a ramp's value when the event falls inside one).
    rate_table : ndarray, shape (E, J)
        The goal's rate (deg/s of motion time) from each event on: non-zero inside a ramp.
    amp_table : ndarray, shape (E, J, M)
    omega, duration : float
    """

    joint_names: tuple[str, ...]
    modelled: np.ndarray
    y0: np.ndarray
    b: np.ndarray
    d: np.ndarray
    a: np.ndarray
    c: np.ndarray
    angular_freq: np.ndarray
    phase: np.ndarray
    event_times: np.ndarray
    goal_table: np.ndarray
    rate_table: np.ndarray
    amp_table: np.ndarray
    omega: float
    duration: float

    @property
    def n_oscillators(self) -> int:
        return int(self.angular_freq.shape[1])


def rest_vector(joint_names: Sequence[str], rest: float | Sequence[float] | Mapping[str, float] | None) -> np.ndarray:
    """Rest pose (degrees) per output joint from a scalar, a sequence or a name -> degrees mapping."""
    n = len(joint_names)
    if rest is None:
        return np.zeros(n)
    if isinstance(rest, Mapping):
        unknown = set(rest) - set(joint_names)
        if unknown:
            raise ValueError(f"rest pose names unknown joints: {sorted(unknown)}")
        return np.array([float(rest.get(name, 0.0)) for name in joint_names])
    arr = np.asarray(rest, dtype=np.float64)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"rest pose must have one value per joint ({n}), got shape {arr.shape}")
    return arr.copy()


def build_layout(motion: LearnedMotion, joint_names: Sequence[str], rest: np.ndarray) -> NetworkLayout:
    """Lay ``motion`` out on ``joint_names``; joints it does not model hold ``rest``.

    Schedule knots at or after ``motion.duration`` are never reached (playback
    loops or ends there) and are dropped.

    Raises
    ------
    ValueError
        When the motion models a joint that is not among ``joint_names``.
    """
    names = tuple(joint_names)
    extra = [name for name in motion.joint_names if name not in names]
    if extra:
        raise ValueError(f"motion models joints the player does not drive: {extra}")
    n_joints = len(names)
    by_name = {j.name: j for j in motion.joints}
    n_osc = max((j.rhythmic.n_oscillators for j in motion.joints), default=0)
    knots = [0.0]
    for joint in motion.joints:
        knots.extend(joint.discrete.goal_times.tolist())
        knots.extend((joint.discrete.goal_times + joint.discrete.ramps)[joint.discrete.ramps > 0].tolist())
        knots.extend(joint.rhythmic.amp_times.tolist())
    event_times = np.unique(np.asarray(knots))
    event_times = event_times[event_times < motion.duration]

    modelled = np.zeros(n_joints, dtype=bool)
    y0, b, d = rest.copy(), np.full(n_joints, REST_B), np.full(n_joints, REST_D)
    a, c = np.full((n_joints, 1), REST_A), np.full((n_joints, 1), REST_C)
    angular_freq, phase = np.zeros((n_joints, n_osc)), np.zeros((n_joints, n_osc))
    goal_table = np.repeat(rest[None, :], event_times.size, axis=0)
    rate_table = np.zeros((event_times.size, n_joints))
    amp_table = np.zeros((event_times.size, n_joints, n_osc))
    for j, name in enumerate(names):
        joint = by_name.get(name)
        if joint is None:
            continue
        disc, rhy = joint.discrete, joint.rhythmic
        modelled[j] = True
        y0[j], b[j], d[j] = disc.y0, disc.b, disc.d
        a[j, 0], c[j, 0] = rhy.a, rhy.c
        m = rhy.n_oscillators
        angular_freq[j, :m] = rhy.freq_ratio * motion.omega
        phase[j, :m] = rhy.phase
        value, rate = goal_path_per_step(disc.goal_times, disc.goals[None, :], disc.ramps, event_times)
        goal_table[:, j] = value[:, 0]
        if rate is not None:
            rate_table[:, j] = rate[:, 0]
        if m:
            amp_table[:, j, :m] = rhy.amplitudes[:, np.searchsorted(rhy.amp_times, event_times, side="right") - 1].T
    return NetworkLayout(names, modelled, y0, b, d, a, c, angular_freq, phase, event_times, goal_table, rate_table,
                         amp_table,
                         float(motion.omega), float(motion.duration))
