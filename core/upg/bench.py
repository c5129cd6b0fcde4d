"""``python -m core bench playback``: cost of the on-line tick and of batch rollouts.

* on-line tick: :meth:`MotionPlayer.step` on an ``--joints`` x ``--oscillators``
  network (default 18 x 6) playing a looping motion with goal and amplitude
  knots, so knot crossings and loop wraps are part of the sample;
* batch rollout: :func:`rollout_joint_batch` of ``--population`` candidate
  4-oscillator networks over ``--steps`` integration steps, with the numba
  kernels (their JIT compile or cache load is timed and reported, not counted)
  and with the numpy fallback;
* adaptive pool: steps per second of the compiled pool kernel, with the time
  of its first call (numba compilation or cache load) reported on its own.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from core.upg import kernels
from core.upg.adaptive import HAVE_NUMBA, AdaptiveOscillatorPool
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from core.upg.player import MotionPlayer
from core.upg.rollout import rollout_joint_batch


def add_playback_bench_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--joints", type=int, default=18, help="joints of the on-line network (default 18)")
    parser.add_argument("--oscillators", type=int, default=6, help="oscillators per joint on-line (default 6)")
    parser.add_argument("--ticks", type=int, default=5000, help="timed on-line ticks (default 5000)")
    parser.add_argument("--tick-dt", type=float, default=0.01, help="on-line tick (s, default 0.01)")
    parser.add_argument("--population", type=int, default=64, help="candidates per batch rollout (default 64)")
    parser.add_argument("--steps", type=int, default=1000, help="integration steps per rollout (default 1000)")
    parser.add_argument("--dt", type=float, default=0.005, help="rollout step (s, default 0.005)")
    parser.add_argument("--repeats", type=int, default=20, help="timed batch rollouts (default 20)")
    parser.add_argument("--seed", type=int, default=0)


def bench_motion(n_joints: int, n_osc: int, rng: np.random.Generator, duration: float = 4.0) -> LearnedMotion:
    """A looping motion shaped like a learned one: 3 goals and 3 amplitude knots per joint.

    Its joints are the Bioloid's (up to its 18), so the engine's own player factory can build it.
    """
    from core.robot import load_profile

    names = load_profile("bioloid").joint_names
    joints = []
    for j in range(n_joints):
        disc = DiscretePart(rng.uniform(-30, 30), [0.0, 0.9, 2.8], rng.uniform(-60, 60, 3), b=rng.uniform(10, 30),
                            d=rng.uniform(5, 15))
        rhy = RhythmicPart(np.arange(1, n_osc + 1, dtype=float), rng.uniform(-np.pi, np.pi, n_osc), [0.0, 0.7, 3.1],
                           rng.uniform(0, 15, (n_osc, 3)), a=12.0, c=5.0)
        joints.append(JointModel(names[j] if j < len(names) else f"joint{j}", disc, rhy))
    return LearnedMotion(tuple(joints), omega=2 * np.pi * 0.9, duration=duration, dt=0.005)


def time_ticks(player: MotionPlayer, n_ticks: int, dt: float) -> np.ndarray:
    """Seconds per :meth:`MotionPlayer.step`, shape (n_ticks,)."""
    for _ in range(200):  # warm-up: past the first cache fills
        player.step(dt)
    out = np.empty(n_ticks)
    clock = time.perf_counter
    for k in range(n_ticks):
        t0 = clock()
        player.step(dt)
        out[k] = clock() - t0
    return out


def time_rollouts(n_pop: int, n_steps: int, dt: float, repeats: int, rng: np.random.Generator,
                  use_numba: bool = True) -> tuple[float, np.ndarray]:
    """(first call, later calls) in seconds for batch rollouts of 4-oscillator candidates."""
    n_osc = 4
    times = np.arange(n_steps + 1) * dt
    span = times[-1]
    params = dict(
        y0=rng.uniform(-30, 30, n_pop), goal_times=np.array([0.0, 0.25, 0.6]) * span,
        goals=rng.uniform(-60, 60, (n_pop, 3)), b=20.0, d=10.0, omega=rng.uniform(4, 8, n_pop),
        freq_ratio=np.tile(np.arange(1.0, n_osc + 1), (n_pop, 1)), phase=rng.uniform(-np.pi, np.pi, (n_pop, n_osc)),
        amp_times=np.array([0.0, 0.2, 0.7]) * span, amplitudes=rng.uniform(0, 20, (n_pop, n_osc, 3)), a=12.0, c=5.0,
    )
    t0 = time.perf_counter()
    rollout_joint_batch(**params, times=times, dt=dt, use_numba=use_numba)
    first = time.perf_counter() - t0
    later = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        rollout_joint_batch(**params, times=times, dt=dt, use_numba=use_numba)
        later[k] = time.perf_counter() - t0
    return first, later


def time_pool(n_steps: int = 200_000, dt: float = 0.001) -> tuple[float, float]:
    """(first call, steps per second) of the adaptive pool's kernel (4 oscillators)."""
    pool = AdaptiveOscillatorPool([8.0, 18.0, 29.0, 41.0])
    signal = np.sin(10.0 * np.arange(n_steps) * dt)
    t0 = time.perf_counter()
    pool.learn(signal[:10], dt)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    pool.learn(signal, dt)
    return first, n_steps / (time.perf_counter() - t0)


def run_playback_bench(args: argparse.Namespace) -> int:
    rng = np.random.default_rng(args.seed)
    motion = bench_motion(args.joints, args.oscillators, rng)
    if args.joints <= 18:
        # The player `play` and the app get: the engine's factory (the robot's joint order, rest pose and
        # speed limits), not a bare MotionPlayer.
        from core.playback.engine import default_player_factory
        from core.robot import load_profile

        player, how = default_player_factory(motion, load_profile("bioloid"), True), "the engine's player factory"
    else:
        player, how = MotionPlayer(motion, loop=True), "a bare MotionPlayer (more joints than the Bioloid has)"
    ticks = time_ticks(player, args.ticks, args.tick_dt) * 1e6
    print(f"on-line tick, {args.joints} joints x {args.oscillators} oscillators, dt {args.tick_dt * 1e3:g} ms, "
          f"{args.ticks} ticks ({how}; 200 warm-up ticks before them not counted): median {np.median(ticks):.1f} us, "
          f"p99 {np.percentile(ticks, 99):.1f} us, max {ticks.max():.1f} us (target median <= 50 us)")
    what = f"{args.population} candidates x 4 oscillators, {args.steps} steps of {args.dt * 1e3:g} ms"
    if kernels.HAVE_NUMBA:
        compile_s = kernels.warm_up()
        first, later = time_rollouts(args.population, args.steps, args.dt, args.repeats, rng)
        print(f"batch rollout (numba), {what}: median {np.median(later) * 1e3:.1f} ms, min {later.min() * 1e3:.1f} ms "
              f"over {args.repeats} (target <= 50 ms); JIT compile or cache load, not counted: {compile_s * 1e3:.0f} ms; "
              f"first call after it {first * 1e3:.1f} ms")
    else:
        print("batch rollout (numba): not installed, numpy fallback only")
    first, later = time_rollouts(args.population, args.steps, args.dt, args.repeats, rng, use_numba=False)
    print(f"batch rollout (numpy fallback), {what}: median {np.median(later) * 1e3:.1f} ms, "
          f"min {later.min() * 1e3:.1f} ms over {args.repeats} (first call {first * 1e3:.1f} ms)")
    first_pool, rate = time_pool()
    how = "numba-compiled (first call = compile or cache load)" if HAVE_NUMBA else "pure Python (numba not installed)"
    print(f"adaptive pool kernel, 4 oscillators: {rate / 1e6:.2f} M steps/s, {how}: first call {first_pool * 1e3:.0f} ms")
    return 0
