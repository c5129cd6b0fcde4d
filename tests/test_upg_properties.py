"""Property tests of the UPG dynamics over random parameters and initial conditions.

Each bound is derived in the test's docstring from the equations in
``core/upg/hopf.py`` and ``core/upg/discrete.py``.
"""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings, strategies as st

from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from core.upg.player import MotionPlayer

TWO_PI = 2 * np.pi


def joint_motion(amps, ratios=(1.0,), phases=None, omega=6.0, a=10.0, c=5.0, y0=10.0, goals=(10.0,),
                 goal_times=(0.0,), amp_times=(0.0,), b=20.0, d=10.0, duration=1000.0, n_joints=1):
    """A motion of ``n_joints`` identical-shaped joints; ``amps`` is (M, Ka) (or (J, M, Ka))."""
    amps = np.asarray(amps, dtype=float)
    if amps.ndim == 2:
        amps = np.repeat(amps[None], n_joints, axis=0)
    phases = np.zeros((n_joints, len(ratios))) if phases is None else np.asarray(phases, dtype=float).reshape(n_joints, -1)
    joints = tuple(
        JointModel(f"j{k}", DiscretePart(y0, list(goal_times), list(goals), b=b, d=d),
                   RhythmicPart(list(ratios), phases[k], list(amp_times), amps[k], a=a, c=c))
        for k in range(n_joints))
    return LearnedMotion(joints, omega=omega, duration=duration)


def run(player, dt, n):
    return np.array([player.step(dt) for _ in range(n)])


@settings(max_examples=25, deadline=None)
@given(amp=st.floats(1, 60), omega=st.floats(2, 12), ratio=st.floats(0.5, 3), a=st.floats(5, 20),
       kick=st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8)))
def test_limit_cycle_has_radius_amplitude_and_period_two_pi_over_w(amp, omega, ratio, a, kick):
    """Started off the cycle, the state settles on radius A and the output repeats every 2 pi / w."""
    player = MotionPlayer(joint_motion([[amp]], ratios=(ratio,), omega=omega, a=a))
    player.kick(0, kick[0] * amp, kick[1] * amp)
    for _ in range(10):  # 20 / a: radial and phase errors shrink by e^-20 (exact steps of any size)
        player.step(2.0 / a)
    w = ratio * omega
    period = TWO_PI / w
    dt = period / 400
    rel = run(player, dt, 850)[:, 0] - 10.0
    r, _, delta = player.oscillator_state(0)
    assert abs(r - amp) <= 1e-6 * amp and abs(delta) < 1e-6
    # sampled 400 times a cycle the peaks are within 1 - cos(pi/400) = 3e-5 of A
    assert abs(rel.max() - amp) <= 1e-4 * amp and abs(rel.min() + amp) <= 1e-4 * amp
    up = np.flatnonzero((rel[:-1] < 0) & (rel[1:] >= 0))
    t_cross = (up + rel[up] / (rel[up] - rel[up + 1])) * dt  # linear interpolation of each crossing
    measured = np.diff(t_cross).mean()
    assert abs(measured - period) <= 1e-4 * period


@settings(max_examples=30, deadline=None)
@given(amp=st.floats(2, 60), freq_hz=st.floats(0.5, 1.5), a=st.floats(8, 20), direction=st.floats(0, TWO_PI),
       when=st.floats(0.0, 2.0))
def test_kick_of_half_the_amplitude_recovers_within_one_cycle(amp, freq_hz, a, direction, when):
    """After a kick of |dx, dz| = A/2 the state is within 5% (of A) of the locked cycle point one cycle later.

    The radius error (<= A/2) decays as e^{-a t}; the phase error (|delta| <= pi/6 for
    such a kick) as tan(delta/2) e^{-kappa t}, kappa = a. With a T >= 8 / 1.5 = 5.3 both
    are below 0.5% after one period T, so 5% holds with a wide margin.
    """
    omega = TWO_PI * freq_hz
    player = MotionPlayer(joint_motion([[amp]], omega=omega, a=a))
    run(player, 0.05, int(when / 0.05))
    player.kick(0, 0.5 * amp * np.cos(direction), 0.5 * amp * np.sin(direction))
    run(player, TWO_PI / omega / 100, 100)  # exactly one period
    r, _, delta = player.oscillator_state(0)
    assert abs(r * np.exp(1j * delta) - amp) <= 0.05 * amp


@settings(max_examples=25, deadline=None)
@given(kind=st.sampled_from(["amplitude", "tempo", "offset", "goal"]), factor=st.floats(0, 3),
       tempo=st.floats(0.25, 4), shift=st.floats(-60, 60), amps=st.tuples(st.floats(0, 30), st.floats(0, 30)),
       omega=st.floats(2, 10), a=st.floats(5, 20), b=st.floats(5, 50))
def test_modulation_mid_run_changes_the_output_continuously(kind, factor, tempo, shift, amps, omega, a, b):
    """The largest per-step change after a modulation at t = 0.3 s stays below dt * L.

    ``out = y + sum r_i cos(theta_i)``, so ``|out'| <= |y'| + sum (|r_i'| + r_i |theta_i'|)``:
    * amplitude x k: rho and r move monotonically between A_i and k A_i, so
      ``|r_i'| = a |rho_i - r_i| <= a |k - 1| A_i`` and ``r_i <= max(1, k) A_i``;
    * tempo -> k: only the phase speeds change, ``|theta_i'| <= max(1, k) w_i``;
    * goal or offset step D: the discrete state stays in the wedge
      ``-(b/2)|e| <= v <= 0`` (``core/upg/discrete.py``), so ``|y'| <= |v| <= (b/2)|D|``.
    A jump would instead move the output by the whole change (|A (k-1)|, |D|) in one step.
    """
    ratios, dt, y0 = (1.0, 2.0), 0.001, 10.0
    goal_times, goals = ((0.0, 0.3), (y0, y0 + shift)) if kind == "goal" else ((0.0,), (y0,))
    player = MotionPlayer(joint_motion(np.array(amps)[:, None], ratios=ratios, omega=omega, a=a, b=b,
                                       y0=y0, goals=goals, goal_times=goal_times))
    run(player, 0.01, 25)
    before = run(player, dt, 50)
    w = np.array(ratios) * omega
    amp = np.array(amps)
    if kind == "amplitude":
        player.set_amplitude(factor)
        bound = np.sum(a * abs(factor - 1) * amp + max(1.0, factor) * amp * w)
    elif kind == "tempo":
        player.set_tempo(tempo)
        bound = max(1.0, tempo) * np.sum(amp * w)
    else:
        if kind == "offset":
            player.set_offset(shift)
        bound = 0.5 * b * abs(shift) + np.sum(amp * w)
    after = run(player, dt, 700)
    steps = np.abs(np.diff(np.vstack([before, after])[:, 0]))
    assert steps.max() <= bound * dt * (1 + 1e-6) + 1e-12


@settings(max_examples=20, deadline=None)
@given(phases=st.lists(st.floats(-np.pi, np.pi), min_size=6, max_size=6),
       kicks=st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=6, max_size=6),
       omega=st.floats(3, 9), a=st.floats(5, 20))
@example(phases=[0.0] * 6, kicks=[(0.0, 0.0)] * 5 + [(-13.0, 0.0)], omega=3.0, a=5.0)  # lands at delta = pi
def test_coupled_oscillators_lock_at_their_prescribed_phase_offsets(phases, kicks, omega, a):
    """Three joints x two harmonics, each kicked off its phase, end up at ratio_i * phi_c + phase_i.

    Checked on the outputs: a least-squares fit of cos/sin at w and 2w over two
    clock cycles gives each component's phase, to compare with the model's.
    """
    ratios = (1.0, 2.0)
    amps = np.full((3, 2, 1), 12.0)
    player = MotionPlayer(joint_motion(amps, ratios=ratios, phases=phases, omega=omega, a=a, n_joints=3))
    for j in range(3):
        for i in range(2):
            player.kick(j, *kicks[2 * j + i], oscillator=i)
    for _ in range(30):  # 30 / a: tan(delta/2) (capped at 1e6 for delta = pi) shrinks by e^-30
        player.step(1.0 / a)
    t0 = player.time
    dt = TWO_PI / omega / 100
    n = 200
    out = run(player, dt, n) - 10.0
    t = t0 + dt * np.arange(1, n + 1)
    basis = np.column_stack([f(r * omega * t) for r in ratios for f in (np.cos, np.sin)])
    coef, *_ = np.linalg.lstsq(basis, out, rcond=None)
    fitted = np.arctan2(-coef[1::2], coef[0::2])  # R cos(x + p) = R cos p cos x - R sin p sin x
    prescribed = np.asarray(phases).reshape(3, 2).T
    err = (fitted - prescribed + np.pi) % TWO_PI - np.pi
    assert np.abs(err).max() < 1e-6


@settings(max_examples=25, deadline=None)
@given(amp=st.floats(1, 60), a=st.floats(5, 20), c=st.floats(0.5, 10), omega=st.floats(2, 12),
       switch_on=st.booleans())
def test_rhythm_switches_off_and_on_smoothly(amp, a, c, omega, switch_on):
    """Amplitude schedule A -> 0 (or 0 -> A) at t = 0.5 s: the radius moves monotonically,
    never negative, the output stays within the radius of the offset, steps stay below
    ``dt (a A + w A)`` (as in the modulation test), and off means back at the offset."""
    sched = [[0.0, amp]] if switch_on else [[amp, 0.0]]
    player = MotionPlayer(joint_motion(sched, omega=omega, a=a, c=c, amp_times=(0.0, 0.5)))
    dt = 0.001
    radii, outs = [], []
    # exact 50 ms steps, 1 ms ticks around the switch, then 50 ms until the slower rate has decayed by e^-25
    fine = slice(8, 808)  # 0.4 .. 1.2 s
    for tick in [0.05] * 8 + [dt] * 800 + [0.05] * int(25.0 / min(a, c) / 0.05):
        outs.append(player.step(tick)[0])
        radii.append(player.oscillator_state(0)[0])
    radii, rel = np.array(radii), np.array(outs) - 10.0
    assert np.all(radii >= -1e-12 * amp)  # r = A + (r - A): round-off only
    assert np.all(np.diff(radii) >= -1e-12 * amp) if switch_on else np.all(np.diff(radii) <= 1e-12 * amp)
    assert np.all(np.abs(rel) <= radii + 1e-9 * amp)
    assert np.abs(np.diff(rel[fine])).max() <= dt * (a * amp + omega * amp) * (1 + 1e-6)
    if switch_on:
        assert abs(radii[-1] - amp) <= 1e-6 * amp
    else:
        assert np.abs(rel[-10:]).max() <= 1e-6 * amp
