"""``python -m core bench continue DATA...``: learn the first part of each clip, play on, judge what follows.

The protocol of ``metrics.md`` ("Continuation", :mod:`core.optim.continuation`)
on every BVH and MSR clip under the given folders, for each learner (its
default settings, fixed before the run) and the three baselines (hold, repeat,
Fourier) computed in the same run on the same windows. Learning time is the
wall time of one clip's fit (all joints) in a worker with single-threaded BLAS.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from core.optim.continuation import BASELINE_PARAMS, BASELINES, fine_grid, score_prediction, split_clip

ROW_KEYS = ("method", "nrmse_median", "nrmse_mean", "aligned_nrmse_median", "rhythm_kept_pct", "rhythm_share_median",
            "amplitude_ratio_median", "offset_error_median", "params_per_joint_median", "samples_per_joint_median",
            "train_time_median_s", "n_trajectories")


def add_continue_bench_args(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``bench continue``."""
    parser.add_argument("data", nargs="+", metavar="DATA", help="folders (searched recursively) or clip files: "
                        "BVH (*.bvh) and MSR Action3D (*_skeleton3D.txt)")
    parser.add_argument("--optimizers", default="fast,enac", help="comma-separated learners (default fast,enac)")
    parser.add_argument("--train-fraction", type=float, default=0.5, help="share of each clip learned (default 0.5)")
    parser.add_argument("--window-end", type=float, default=0.8, help="end of the scored window (default 0.8)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every learner (default 0)")
    parser.add_argument("--robot", default="bioloid", help="robot profile (default bioloid)")
    parser.add_argument("--limit", type=int, default=None, help="only the first N clips (sorted by path)")
    parser.add_argument("--json", default=None, metavar="OUT", help="write rows, failures and per-joint results")


def find_clips(paths: list[str]) -> list[Path]:
    """Every BVH and MSR skeleton file under ``paths`` (files are taken as they are), sorted, unique."""
    out: set[Path] = set()
    for p in map(Path, paths):
        if p.is_file():
            out.add(p)
        elif p.is_dir():
            out.update(q for q in p.rglob("*") if q.is_file() and (q.suffix.lower() == ".bvh"
                                                                  or q.name.endswith("_skeleton3D.txt")))
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    return sorted(out)


def count_parameters(motion, name: str) -> int:
    """Numbers the joint model ``name`` holds that were fitted (metrics.md, "parameters per joint").

    Initial value, goals and ramp lengths always; goal and amplitude knot times when the
    learner chose them (``meta["structure"]["learned_times"]``), not when they
    are a fixed grid; per oscillator its phase and its amplitude at each knot
    inside a rhythmic section (or at every knot, without sections), plus one
    frequency per joint with oscillators. The stiffness b counts when the learner
    picked it for the joint (settings ``b = 0``: chosen from a grid by the
    criterion, a fitted number); given in the settings, it and the other rate
    constants (d, a, c) are settings and are not counted.
    """
    joint = motion.joint(name)
    disc, rhy = joint.discrete, joint.rhythmic
    learned_times = bool((motion.meta.get("structure") or {}).get("learned_times", False))
    picked_b = (motion.meta.get("settings") or {}).get("b") == 0.0
    count = 1 + disc.goals.size + int(np.count_nonzero(disc.ramps))   # initial value, goals, ramp lengths
    count += int(picked_b)
    times = set(disc.goal_times[1:].tolist())
    m = rhy.n_oscillators
    if m:
        count += 1 + m  # the joint's frequency, then a phase per oscillator
        spans = [(s.start, s.end) for s in getattr(motion, "sections", ()) if getattr(s, "rhythmic", False)]
        if spans:
            inside = [any(a - 1e-9 <= t < b for a, b in spans) for t in rhy.amp_times]
            count += m * int(np.sum(inside))
        else:
            count += int(rhy.amplitudes.size)
        times |= set(rhy.amp_times[1:].tolist())
    if learned_times:
        count += len(times)
    return int(count)


def clip_and_seen_part(path: str, robot: str, train_fraction: float, window_end: float):
    """The whole clip's robot angles (what is scored) and the seen part's, processed alone.

    The capture pipeline (glitch repair from the clip's medians, zero-phase smoothing) run on
    the whole clip lets what comes after the cut shape its last seen frames (up to 1.3 degrees
    on the waves): the learner gets the first part as a recording of it alone would give it.

    Returns
    -------
    (JointTrajectory, JointTrajectory)
        The whole clip, shape (n, J); the seen part, shape (n_train, J), the same joints.
    """
    from core.capture.pipeline import clip_to_robot
    from core.optim.data import load_skeleton_file
    from core.robot import load_profile
    from core.skeleton import SkeletonClip

    clip = load_skeleton_file(path)
    profile = load_profile(robot)
    whole = clip_to_robot(clip, profile)
    n = split_clip(whole, train_fraction, window_end).n_train
    head = SkeletonClip(clip.joint_set, clip.times[:n], clip.positions[:n], clip.valid[:n], clip.source,
                        None if clip.orientations is None else clip.orientations[:n], dict(clip.meta))
    seen = clip_to_robot(head, profile)
    if seen.joints != whole.joints or seen.n_frames != n:
        raise ValueError(f"{path}: the seen part's angles do not match the clip's ({seen.n_frames} of {n} frames)")
    return whole, seen


def run_clip(path: str, optimizers: list[str], seed: int, robot: str, train_fraction: float,
             window_end: float) -> tuple[list[dict], list[dict]]:
    """Every learner and baseline on one clip: (per-joint result dicts, failures)."""
    from core.optim.base import fit
    from core.optim.metrics import oscillator_part, rhythm_share
    from core.playback.offline import commanded_path
    from core.robot import load_profile

    rows: list[dict] = []
    failures: list[dict] = []
    try:
        traj, seen = clip_and_seen_part(path, robot, train_fraction, window_end)
        split = split_clip(traj, train_fraction, window_end)
    except Exception as exc:  # noqa: BLE001 - one unreadable clip is reported, the run goes on
        return [], [{"clip": path, "method": None, "error": f"{type(exc).__name__}: {exc}"}]
    if not split.scored:      # the same for every method: counted and said by run()
        return [], [{"clip": path, "method": None, "error": "no scored joint (nothing moves >= 10 degrees)",
                     "unscored": True}]
    profile = load_profile(robot)
    times = split.times
    fine = fine_grid(split)
    train = seen
    n_valid = {traj.joints[k]: int(train.valid[:, k].sum()) for k in split.scored}
    for name in optimizers:
        t0 = time.perf_counter()
        try:
            motion = fit(train, name, seed=seed)
            elapsed = time.perf_counter() - t0
            # What the robot is commanded with the loop held (play --sustain, the GUI's Hold): the
            # engine's player through the safety layer, at the engine's rate (core.playback.offline).
            fine_pred = commanded_path(motion, profile, fine, hold=True)
            cols = [motion.joint_names.index(j) if j in motion.joint_names else -1 for j in traj.joints]
            full = np.column_stack([fine_pred[:, c] if c >= 0 else np.full(fine.size, np.nan) for c in cols])
            osc = oscillator_part(motion, times[:split.n_train])
        except Exception as exc:  # noqa: BLE001
            failures.append({"clip": path, "method": name, "error": f"{type(exc).__name__}: {exc}",
                             "trace": traceback.format_exc(limit=3)})
            # Every trial counts: a failed clip scores its joints as lost (NRMSE inf, rhythm not kept).
            lost = np.full((times.size, len(traj.joints)), np.nan)
            for jc in score_prediction(split, lost):
                jc.samples = n_valid[jc.joint]
                rows.append(_row(name, path, jc, time.perf_counter() - t0))
            continue
        for jc in score_prediction(split, full[:times.size], fine, full):
            k = traj.joints.index(jc.joint)
            if jc.joint in motion.joint_names:
                jc.params = count_parameters(motion, jc.joint)
                c = motion.joint_names.index(jc.joint)
                n = split.n_train
                jc.rhythm_share = rhythm_share(train.angles[:, k], osc[:, c], times[:n], train.valid[:, k])
            jc.samples = n_valid[jc.joint]
            rows.append(_row(name, path, jc, elapsed))
    for name, predict in BASELINES.items():
        full = predict(split, fine)
        for jc in score_prediction(split, full[:times.size], fine, full):
            jc.params = BASELINE_PARAMS[name]
            jc.samples = n_valid[jc.joint]
            rows.append(_row(name, path, jc, float("nan")))
    return rows, failures


def _row(method: str, clip: str, jc, train_time: float) -> dict:
    d = asdict(jc)
    d.pop("extra", None)
    d.update(method=method, clip=clip, train_time_s=train_time)
    return d


def summarize_rows(results: list[dict], methods: list[str]) -> list[dict]:
    """One row per method with the figures ``--json`` promises (medians over scored joints)."""

    def med(values):
        # None and NaN: the figure does not apply; inf (a lost prediction) counts, as the worst
        v = np.asarray([x for x in values if x is not None and not np.isnan(x)], dtype=np.float64)
        return float(np.median(v)) if v.size else float("nan")

    out = []
    for m in methods:
        mine = [r for r in results if r["method"] == m]
        moving = [r for r in mine if r["moving"]]
        per_clip = {r["clip"]: r["train_time_s"] for r in mine}
        nrmse = np.asarray([r["nrmse"] for r in mine], dtype=np.float64)
        out.append({
            "method": m,
            "nrmse_median": float(np.median(nrmse)) if nrmse.size else float("nan"),
            "nrmse_mean": float(np.mean(nrmse)) if nrmse.size else float("nan"),
            "aligned_nrmse_median": med(r["aligned_nrmse"] for r in mine) if m != "hold" else float("nan"),
            "rhythm_kept_pct": float(100.0 * np.mean([r["rhythm_kept"] for r in moving])) if moving else float("nan"),
            "rhythm_share_median": med(r["rhythm_share"] for r in mine),
            "amplitude_ratio_median": med(r["amplitude_ratio"] for r in moving),
            "offset_error_median": med(r["offset_error"] for r in mine),
            "params_per_joint_median": med(r["params"] for r in mine),
            "samples_per_joint_median": med(r["samples"] for r in mine),
            "train_time_median_s": med(per_clip.values()),
            "n_trajectories": len(mine),
        })
    return out


def format_table(rows: list[dict]) -> str:
    """The stdout table."""

    def f(x, spec):
        return "-" if x is None or not np.isfinite(x) else format(x, spec)

    head = (f"{'method':<9s} {'raw med %':>9s} {'raw mean %':>10s} {'aligned %':>9s} {'kept %':>7s} "
            f"{'share':>6s} {'amp ratio':>9s} {'offset %':>8s} {'params':>7s} {'samples':>7s} {'time':>9s} {'trajs':>6s}")
    lines = [head]
    for r in rows:
        t = r["train_time_median_s"]
        lines.append(f"{r['method']:<9s} {f(r['nrmse_median'], '9.2f')} {f(r['nrmse_mean'], '10.2f')} "
                     f"{f(r['aligned_nrmse_median'], '9.2f')} {f(r['rhythm_kept_pct'], '7.1f')} "
                     f"{f(r['rhythm_share_median'], '6.2f')} {f(r['amplitude_ratio_median'], '9.2f')} "
                     f"{f(r['offset_error_median'], '8.2f')} {f(r['params_per_joint_median'], '7.1f')} "
                     f"{f(r['samples_per_joint_median'], '7.0f')} "
                     f"{'-' if not np.isfinite(t) else f'{t * 1000:.1f} ms':>9s} {r['n_trajectories']:6d}")
    return "\n".join(lines)


def _worker_init() -> None:
    from core.optim.bench import _worker_init as init

    init()


def run_continue_bench(args: argparse.Namespace) -> int:
    """Run the benchmark; prints the table, writes ``--json``; 0, or 2 when no clip was found."""
    from core.optim.base import get_learner
    from core.optim.threads import limit_blas_threads

    names = [x.strip() for x in args.optimizers.split(",") if x.strip()]
    for n in names:
        get_learner(n)  # unknown names fail before any work
    clips = find_clips(args.data)
    if args.limit is not None:
        clips = clips[:args.limit]
    if not clips:
        print(f"error: no BVH or MSR clips under {', '.join(args.data)}")
        return 2
    settings = {n: asdict(get_learner(n).Settings()) for n in names}
    print(f"data: {', '.join(str(Path(p).resolve()) for p in args.data)} ({len(clips)} clips)")
    print(f"train fraction {args.train_fraction}, window to {args.window_end}, robot {args.robot}, "
          f"seed {args.seed}, jobs {args.jobs}")
    for n in names:
        print(f"settings {n}: {json.dumps(settings[n])}")
    t0 = time.perf_counter()
    results: list[dict] = []
    failures: list[dict] = []
    work = (names, args.seed, args.robot, args.train_fraction, args.window_end)
    if args.jobs <= 1:
        limit_blas_threads(1)
        _worker_init()
        outs = (run_clip(str(c), *work) for c in clips)
        for i, (rows, fails) in enumerate(outs):
            results += rows
            failures += fails
            _progress(i + 1, len(clips), t0)
    else:
        with ProcessPoolExecutor(max_workers=args.jobs, initializer=_worker_init) as pool:
            futures = [pool.submit(run_clip, str(c), *work) for c in clips]
            for i, fut in enumerate(futures):
                rows, fails = fut.result()
                results += rows
                failures += fails
                _progress(i + 1, len(clips), t0)
    rows = summarize_rows(results, names + list(BASELINES))
    print(format_table(rows))
    unscored = [f for f in failures if f.get("unscored")]
    failures = [f for f in failures if not f.get("unscored")]
    for fail in failures:
        print(f"FAILED {fail['method'] or 'load'} on {fail['clip']}: {fail['error']}"
              + (" (its joints count as lost)" if fail["method"] else ""))
    from core.run_context import describe, run_context

    context = run_context()
    print(f"{len(clips)} clips ({len(unscored)} with no scored joint, left out for every method), "
          f"{len(failures)} failures, wall time {time.perf_counter() - t0:.1f} s ({args.jobs} jobs); "
          f"{describe(context)}")
    if args.json:
        from core.io.atomic import atomic_write_text

        doc = {"rows": rows, "clips": len(clips), "clips_unscored": [f["clip"] for f in unscored], "run": context,
               "failures": failures, "settings": settings,
               "train_fraction": args.train_fraction, "window_end": args.window_end, "seed": args.seed,
               "robot": args.robot, "trajectories": results}
        atomic_write_text(args.json, json.dumps(_finite(doc), indent=1, default=_json_default, allow_nan=False))
        print(f"wrote {args.json}")
    return 0


def _progress(done: int, total: int, t0: float) -> None:
    if done % 10 == 0 or done == total:
        print(f"  {done}/{total} clips, {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)


def _finite(value):
    """The document with every NaN or infinity as ``null`` (strict JSON)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)) and not np.isfinite(value):
        return None
    return value


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.bool_):
        return bool(value)
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")
