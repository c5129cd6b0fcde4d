"""Parameter vectors <-> UPG joint models, and batched rollouts of a population.

One clip has one :class:`Layout`: the goal-schedule knots, the amplitude-
schedule knots, the number of oscillators M and the constants (b, d, a, c,
dt). A joint's parameters are then one vector ``theta`` of length ``dim``::

    [ y0, goals[0..K-1], log(omega_j), phase[0..M-1], amplitudes[0..M-1, 0..Ka-1] (row-major) ]

Oscillator i of a joint runs at ``(i + 1) * omega_j`` (harmonics of the
joint's own fundamental). Amplitudes are used as ``|value|`` (the model
requires >= 0). In the returned :class:`LearnedMotion` the shared clock
``omega`` is the fundamental of the joint with the largest oscillation and
each oscillator's ``freq_ratio`` is ``(i + 1) * omega_j / omega``.

Rollouts go through :func:`core.upg.rollout.rollout_joint_batch`. The UPG is
shift-invariant (``y - g`` and ``x - y`` only), so every population member is
rolled out from 0 with goals ``goals - y0`` and ``y0`` added afterwards; this
lets members with different ``y0`` (and different joints) share one batch call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart

_TWO_PI = 2.0 * np.pi


def knots(duration: float, spacing: float) -> np.ndarray:
    """Schedule knot times 0, spacing, 2*spacing, ... (all < duration), shape (K,)."""
    n = max(1, int(np.ceil(duration / max(spacing, 1e-6) - 1e-9)))
    return np.arange(n) * (duration / n)


@dataclass
class Layout:
    """Structure shared by every joint of one clip.

    Attributes
    ----------
    goal_times : ndarray, shape (K,)
    amp_times : ndarray, shape (Ka,)
    n_osc : int
        Oscillators per joint (M).
    b, d, a, c, dt : float
        Model constants and integration step.
    """

    goal_times: np.ndarray
    amp_times: np.ndarray
    n_osc: int
    b: float
    d: float
    a: float
    c: float
    dt: float

    @classmethod
    def from_settings(cls, duration: float, settings, n_osc: int | None = None) -> "Layout":
        return cls(knots(duration, settings.goal_spacing_s), knots(duration, settings.amp_spacing_s),
                   settings.max_oscillators if n_osc is None else int(n_osc),
                   settings.b, settings.d, settings.a, settings.c, settings.dt)

    @property
    def n_goals(self) -> int:
        return int(self.goal_times.shape[0])

    @property
    def n_amp(self) -> int:
        return int(self.amp_times.shape[0])

    @property
    def dim(self) -> int:
        return 2 + self.n_goals + self.n_osc * (1 + self.n_amp)

    # slices into theta
    @property
    def s_goals(self) -> slice:
        return slice(1, 1 + self.n_goals)

    @property
    def i_logw(self) -> int:
        return 1 + self.n_goals

    @property
    def s_phase(self) -> slice:
        return slice(2 + self.n_goals, 2 + self.n_goals + self.n_osc)

    @property
    def s_amp(self) -> slice:
        return slice(2 + self.n_goals + self.n_osc, self.dim)

    def pack(self, y0: float, goals: np.ndarray, omega: float, phase: np.ndarray, amplitudes: np.ndarray) -> np.ndarray:
        """One joint's parameters -> theta, shape (dim,)."""
        return np.concatenate([[y0], np.asarray(goals, float), [np.log(omega)], np.asarray(phase, float),
                               np.asarray(amplitudes, float).reshape(-1)])

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """theta (P, dim) -> y0 (P,), goals (P, K), omega (P,), phase (P, M), amplitudes (P, M, Ka)."""
        theta = np.atleast_2d(theta)
        p = theta.shape[0]
        return (theta[:, 0], theta[:, self.s_goals], np.exp(theta[:, self.i_logw]), theta[:, self.s_phase],
                np.abs(theta[:, self.s_amp]).reshape(p, self.n_osc, self.n_amp))

    def rollout(self, theta: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Integrate every member of a population forward.

        Parameters
        ----------
        theta : ndarray, shape (P, dim)
        times : ndarray, shape (n_times,)
            Sample times (s) from 0.

        Returns
        -------
        ndarray, shape (P, n_times)
            Joint output (degrees) at ``times``.
        """
        from core.upg.rollout import rollout_joint_batch

        y0, goals, omega, phase, amps = self.unpack(theta)
        ratio = np.broadcast_to(np.arange(1, self.n_osc + 1, dtype=np.float64), (len(y0), self.n_osc))
        out = rollout_joint_batch(0.0, self.goal_times, goals - y0[:, None], self.b, self.d, omega,
                                  np.ascontiguousarray(ratio), np.ascontiguousarray(phase), self.amp_times,
                                  np.ascontiguousarray(amps), self.a, self.c, times, self.dt)
        return np.asarray(out) + y0[:, None]

    def joint_model(self, name: str, theta: np.ndarray, omega_clock: float) -> JointModel:
        """One joint's UPG network from its theta (oscillators with all-zero schedules dropped)."""
        y0, goals, omega, phase, amps = (v[0] for v in self.unpack(theta[None]))
        keep = amps.max(axis=1) > 1e-9 if self.n_osc else np.zeros(0, bool)
        ratio = np.arange(1, self.n_osc + 1) * omega / omega_clock
        wrapped = (phase + np.pi) % _TWO_PI - np.pi
        if keep.any():
            rhythmic = RhythmicPart(ratio[keep], wrapped[keep], self.amp_times.copy(), amps[keep], self.a, self.c)
        else:
            rhythmic = RhythmicPart(np.zeros(0), np.zeros(0), self.amp_times.copy(), np.zeros((0, self.n_amp)),
                                    self.a, self.c)
        return JointModel(name, DiscretePart(float(y0), self.goal_times.copy(), goals.copy(), self.b, self.d), rhythmic)


def build_motion(layout: Layout, names: list[str], thetas: np.ndarray, duration: float,
                 extra: list[JointModel] | None = None) -> LearnedMotion:
    """A LearnedMotion from per-joint thetas.

    Parameters
    ----------
    layout : Layout
    names : list of str, length J
    thetas : ndarray, shape (J, dim)
    duration : float
    extra : list of JointModel, optional
        Already-built joints (constant joints) appended after the learned ones.
    """
    thetas = np.atleast_2d(thetas)
    omega_clock = 2.0 * np.pi
    if len(names) and layout.n_osc:
        _, _, omega, _, amps = layout.unpack(thetas)
        omega_clock = float(omega[int(np.argmax(amps.max(axis=(1, 2))))])
    joints = [layout.joint_model(n, th, omega_clock) for n, th in zip(names, thetas)]
    joints += list(extra or [])
    return LearnedMotion(joints=tuple(joints), omega=omega_clock, duration=duration, dt=layout.dt)


def constant_joint(name: str, value: float, layout: Layout) -> JointModel:
    """A joint held at ``value`` (no oscillator): for joints that barely move."""
    return JointModel(name, DiscretePart(float(value), np.zeros(1), np.array([float(value)]), layout.b, layout.d),
                      RhythmicPart(np.zeros(0), np.zeros(0), np.zeros(1), np.zeros((0, 1)), layout.a, layout.c))


def describe(layout: Layout, names: list[str], thetas: np.ndarray) -> tuple[dict, dict]:
    """Per-joint oscillator frequencies (Hz) and peak amplitudes (deg), for progress reports."""
    if not len(names):
        return {}, {}
    _, _, omega, _, amps = layout.unpack(np.atleast_2d(thetas))
    h = np.arange(1, layout.n_osc + 1)
    freqs = {n: (h * omega[k] / _TWO_PI).tolist() for k, n in enumerate(names)}
    peak = {n: amps[k].max(axis=1).tolist() if layout.n_osc else [] for k, n in enumerate(names)}
    return freqs, peak
