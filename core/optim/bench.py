"""``python -m core bench learn DATA_DIR``: the paper's Table 1 on MSR Action3D clips.

Every clip (``aAA_sSS_eEE_skeleton3D.txt``) goes through the capture pipeline
to the robot's joint angles; each learner fits the clip with its default
settings (fixed before the run) and the given seed; the motion is rolled out
(integrated) and every joint whose valid samples span >= 10 degrees is scored
(:mod:`core.optim.metrics`). Training time is the wall time of one clip's fit
(all joints), in one worker process with single-threaded BLAS; the CPU time
of the same fit is reported beside it (``cpu median``), since on a shared
machine the wall time also counts other programs' turns on the cores.

The learners' first settings were chosen on subjects 1-3 (:data:`TUNED_SUBJECTS`);
the table is printed for all clips and, separately, for subjects 4 and 5. Since
23 Dec the structure's changes were judged on all five subjects' figures too, so
subjects 4-5 are no longer a held-out test (the table says so): the test of
generalisation is the same command on recordings the project does not have.

Each trajectory also gets its rhythm share (:func:`core.optim.metrics.rhythm_share`:
how much of the band-passed waving the oscillators carry); each row gives its
median over the scored joints of the rhythmic actions
(:data:`core.optim.metrics.RHYTHMIC_ACTIONS`).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

#: Subjects the first default settings were tuned on (later changes looked at all five: see the module docstring).
TUNED_SUBJECTS = (1, 2, 3)
_NAME = re.compile(r"a(\d+)_s(\d+)_e(\d+)_skeleton3D\.txt$")
PAPER = {"enac": ("NLUPGNN (paper)", 93.0, 4.4, 13.3 * 60), "ica": ("UPGNN + ICA (paper)", 89.0, 10.31, 5 * 60),
         "abc": ("UPGNN + HBO/ABC (paper)", 78.0, 32.2, 45 * 60)}


def add_learn_bench_args(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``bench learn``."""
    parser.add_argument("data_dir", metavar="DATA_DIR", nargs="+",
                        help="folders of MSR Action3D *_skeleton3D.txt and/or BVH files (searched recursively)")
    parser.add_argument("--optimizers", default=None, help="comma-separated learners (default: all)")
    parser.add_argument("--subjects", default=None, help="comma-separated subject numbers (default: all)")
    parser.add_argument("--actions", default=None, help="comma-separated action numbers (default: all)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default: 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every learner (default: 0)")
    parser.add_argument("--robot", default="bioloid", help="robot profile (default: bioloid)")
    parser.add_argument("--json", default=None, metavar="OUT.json", help="write rows and per-trajectory results")


def _int_list(text: str | None, what: str) -> list[int] | None:
    if text is None:
        return None
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        from core.optim.base import LearnError

        raise LearnError(f"--{what} must be comma-separated integers, got {text!r}") from None


def select_clips(data_dirs, subjects: list[int] | None, actions: list[int] | None) -> list[Path]:
    """MSR clips (filtered by subject and action) and BVH clips (kept unless a filter is given) under the folders."""
    from core.optim.bench_continue import find_clips

    out = []
    for path in find_clips([str(d) for d in ([data_dirs] if isinstance(data_dirs, (str, Path)) else data_dirs)]):
        m = _NAME.search(path.name)
        if not m:
            if subjects is None and actions is None:
                out.append(path)
            continue
        a, s = int(m.group(1)), int(m.group(2))
        if (subjects is None or s in subjects) and (actions is None or a in actions):
            out.append(path)
    return out


def _worker_init() -> None:
    from core.optim.threads import limit_blas_threads

    limit_blas_threads(1)
    import scipy.optimize  # noqa: F401  (import cost must not count as training time)

    import core.optim.learners  # noqa: F401


def run_clip(path: str, optimizers: list[str], seed: int, robot: str) -> list[dict]:
    """Fit one clip with each learner; one result dict per (learner, scored joint)."""
    from core.optim.base import fit
    from core.optim.data import clip_trajectory
    from core.optim.metrics import RHYTHMIC_ACTIONS, held_excess, playback_excess, score_motion
    from core.robot import load_profile

    from core.optim.bench_continue import count_parameters

    traj = clip_trajectory(path, robot)
    profile = load_profile(robot)
    speeds = dict(zip(profile.joint_names, map(float, profile.max_speed_dps)))
    m = _NAME.search(Path(path).name)
    action, subject, execution = (int(m.group(i)) for i in (1, 2, 3)) if m else (None, None, None)
    rows = []
    for name in optimizers:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            motion = fit(traj, name, seed=seed)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # A learner that fails on a clip is a trial like any other: every joint the
            # metric scores counts as not converged (infinite error), with the reason.
            rows += _failed_rows(traj, name, path, (action, subject, execution), exc,
                                 time.perf_counter() - t0, time.process_time() - c0)
            continue
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
        excess = playback_excess(motion, traj, speeds)
        held = held_excess(motion, traj)
        for sc in score_motion(motion, traj, with_rhythm=True):
            k = traj.joints.index(sc.joint)
            beyond, over = excess.get(sc.joint, (None, None))
            rows.append({"method": name, "clip": Path(path).name, "action": action, "subject": subject,
                         "execution": execution, "joint": sc.joint, "nrmse": sc.nrmse, "range_deg": sc.range_deg,
                         "converged": sc.converged, "rhythm_share": _finite_or_none(sc.rhythm_share),
                         "rhythmic_action": action in RHYTHMIC_ACTIONS if action is not None else True,
                         "params": count_parameters(motion, sc.joint) if sc.joint in motion.joint_names else None,
                         "samples": int(traj.valid[:, k].sum()), "train_time_s": elapsed, "train_cpu_s": cpu,
                         "beyond_range_pct": beyond, "overspeed_ticks_pct": over,
                         "held_beyond_range_pct": held.get(sc.joint)})
        if not any(r["method"] == name for r in rows):
            rows.append({"method": name, "clip": Path(path).name, "action": action, "subject": subject,
                         "execution": execution, "joint": None, "nrmse": None, "range_deg": None,
                         "converged": None, "rhythm_share": None, "rhythmic_action": action in RHYTHMIC_ACTIONS,
                         "train_time_s": elapsed, "train_cpu_s": cpu})
    return rows


def _failed_rows(traj, name: str, path: str, ids: tuple, exc: Exception, elapsed: float, cpu: float) -> list[dict]:
    """Rows of a clip the learner failed on: each scored joint (range >= 10 deg) at infinite error."""
    from core.optim.metrics import RHYTHMIC_ACTIONS

    action, subject, execution = ids
    rows = []
    for k, joint in enumerate(traj.joints):
        valid = traj.valid[:, k] & np.isfinite(traj.angles[:, k])
        if valid.sum() < 2 or np.ptp(traj.angles[valid, k]) < 10.0:
            continue
        rows.append({"method": name, "clip": Path(path).name, "action": action, "subject": subject,
                     "execution": execution, "joint": joint, "nrmse": float("inf"),
                     "range_deg": float(np.ptp(traj.angles[valid, k])), "converged": False, "rhythm_share": None,
                     "rhythmic_action": action in RHYTHMIC_ACTIONS if action is not None else True,
                     "params": None, "samples": int(valid.sum()), "train_time_s": elapsed, "train_cpu_s": cpu,
                     "error": f"{type(exc).__name__}: {exc}"})
    return rows


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def table_rows(results: list[dict], optimizers: list[str]) -> list[dict]:
    """Table 1 rows (one per learner) from per-trajectory results."""
    from core.optim.metrics import summarize

    out = []
    for name in optimizers:
        mine = [r for r in results if r["method"] == name]
        errs = [r["nrmse"] for r in mine if r["joint"] is not None]
        per_clip = {r["clip"]: r["train_time_s"] for r in mine}
        cpu = [r["train_cpu_s"] for r in {r["clip"]: r for r in mine}.values()]
        shares = [r["rhythm_share"] for r in mine
                  if r["joint"] is not None and r.get("rhythmic_action") and r.get("rhythm_share") is not None]
        params = [r["params"] for r in mine if r.get("params") is not None]
        samples = [r["samples"] for r in mine if r.get("samples") is not None]
        beyond = [r["beyond_range_pct"] for r in mine if r.get("beyond_range_pct") is not None]
        over = [r["overspeed_ticks_pct"] for r in mine if r.get("overspeed_ticks_pct") is not None]
        held = [r["held_beyond_range_pct"] for r in mine if r.get("held_beyond_range_pct") is not None]
        out.append({"method": name, **summarize(errs, list(per_clip.values())), "n_clips": len(per_clip),
                    "beyond_range_max_pct": float(np.max(beyond)) if beyond else float("nan"),
                    "beyond_range_p95_pct": float(np.percentile(beyond, 95)) if beyond else float("nan"),
                    "overspeed_ticks_pct": float(np.mean(over)) if over else float("nan"),
                    "held_beyond_range_p95_pct": float(np.percentile(held, 95)) if held else float("nan"),
                    "held_beyond_range_max_pct": float(np.max(held)) if held else float("nan"),
                    "n_held_trajectories": len(held),
                    "params_per_joint_median": float(np.median(params)) if params else float("nan"),
                    "samples_per_joint_median": float(np.median(samples)) if samples else float("nan"),
                    "train_cpu_median_s": float(np.median(cpu)) if cpu else float("nan"),
                    "median_rhythm_share": float(np.median(shares)) if shares else float("nan"),
                    "n_rhythm_trajectories": len(shares)})
    return out


def format_table(rows: list[dict], title: str) -> str:
    nan = float("nan")
    lines = [title, f"{'method':<26s} {'conv. rate %':>12s} {'mean err %':>10s} {'median err %':>12s} "
             f"{'time median':>12s} {'time total':>11s} {'cpu median':>11s} {'trajs':>6s} {'rhythm share':>12s} "
             f"{'params':>7s} {'samples':>7s} {'beyond p95/max %':>16s} {'over-speed %':>12s} "
             f"{'held beyond p95/max %':>21s}"]
    for r in rows:
        lines.append(f"{r['method']:<26s} {r['convergence_rate']:12.1f} {r['mean_nrmse']:10.2f} "
                     f"{r['median_nrmse']:12.2f} {_dur(r['train_time_median_s']):>12s} "
                     f"{_dur(r['train_time_total_s']):>11s} {_dur(r['train_cpu_median_s']):>11s} "
                     f"{r['n_trajectories']:6d} {r['median_rhythm_share']:12.2f} "
                     f"{r.get('params_per_joint_median', nan):7.1f} "
                     f"{r.get('samples_per_joint_median', nan):7.0f} "
                     f"{r.get('beyond_range_p95_pct', nan):7.1f}/{r.get('beyond_range_max_pct', nan):<8.1f} "
                     f"{r.get('overspeed_ticks_pct', nan):12.2f} "
                     f"{r.get('held_beyond_range_p95_pct', nan):10.1f}/{r.get('held_beyond_range_max_pct', nan):<10.1f}")
    return "\n".join(lines)


def _progress(done: int, total: int, t0: float) -> None:
    if done % 10 == 0 or done == total:
        print(f"  {done}/{total} clips, {_dur(time.perf_counter() - t0)}", file=sys.stderr, flush=True)


def _dur(seconds: float) -> str:
    if seconds < 1:
        return f"{seconds * 1000:.0f} ms"
    if seconds < 120:
        return f"{seconds:.2f} s"
    return f"{seconds / 60:.1f} min"


def run_learn_bench(args: argparse.Namespace) -> int:
    """Run the benchmark; prints the tables, writes ``--json``; returns 0 (2 when no clip matched)."""
    from core.optim.base import get_learner, learners
    from core.optim.metrics import RHYTHM_BAND_HZ, RHYTHMIC_ACTIONS
    from core.optim.threads import limit_blas_threads

    names = list(learners()) if args.optimizers is None else [x.strip() for x in args.optimizers.split(",") if x.strip()]
    for n in names:
        get_learner(n)  # unknown names fail before any work
    subjects = _int_list(args.subjects, "subjects")
    actions = _int_list(args.actions, "actions")
    clips = select_clips(args.data_dir, subjects, actions)
    if not clips:
        print(f"error: no MSR (*_skeleton3D.txt) or BVH clips matched in {', '.join(args.data_dir)}")
        return 2
    settings = {n: asdict(get_learner(n).Settings()) for n in names}
    subj = sorted({int(_NAME.search(c.name).group(2)) for c in clips if _NAME.search(c.name)})
    acts = sorted({int(_NAME.search(c.name).group(1)) for c in clips if _NAME.search(c.name)})
    print(f"dataset: {', '.join(str(Path(d).resolve()) for d in args.data_dir)} ({len(clips)} clips)")
    print(f"subjects: {','.join(map(str, subj))}   actions: {','.join(map(str, acts))}   robot: {args.robot}   "
          f"seed: {args.seed}   jobs: {args.jobs}")
    for n in names:
        print(f"settings {n}: {json.dumps(settings[n])}")
    t0 = time.perf_counter()
    results: list[dict] = []
    if args.jobs <= 1:
        limit_blas_threads(1)
        _worker_init()
        for i, c in enumerate(clips):
            results += run_clip(str(c), names, args.seed, args.robot)
            _progress(i + 1, len(clips), t0)
    else:
        with ProcessPoolExecutor(max_workers=args.jobs, initializer=_worker_init) as pool:
            futures = [pool.submit(run_clip, str(c), names, args.seed, args.robot) for c in clips]
            for i, f in enumerate(futures):
                results += f.result()
                _progress(i + 1, len(clips), t0)
    wall = time.perf_counter() - t0
    failed = sorted({(r["method"], r["clip"], r["error"]) for r in results if r.get("error")})
    if failed:
        print(f"learner failures: {len(failed)} clip runs (their scored joints count as not converged):")
        for method, clip, error in failed[:10]:
            print(f"  {method} on {clip}: {error}")
    joints = sorted({r["joint"] for r in results if r["joint"]})
    print(f"scored joints (range >= 10 deg): {', '.join(joints)}")
    rows = table_rows(results, names)
    print(format_table(rows, "\nall selected clips:"))
    held = [r for r in results if r["subject"] is not None and r["subject"] not in TUNED_SUBJECTS]
    rows_held = table_rows(held, names) if held else []
    if held:
        print(format_table(rows_held, f"\nsubjects other than {TUNED_SUBJECTS} (not held out: later setting changes "
                                      "were judged on every subject's figures too):"))
    paper = [{"method": PAPER[n][0], "convergence_rate": PAPER[n][1], "mean_nrmse": PAPER[n][2],
              "train_time_total_s": PAPER[n][3]} for n in names if n in PAPER]
    if paper:
        print("\npaper's Table 1 (its own definitions and data): " + "; ".join(
            f"{p['method']}: {p['convergence_rate']:.0f} % / {p['mean_nrmse']} % / {p['train_time_total_s'] / 60:.1f} min"
            for p in paper))
    print("rhythm share: median over the scored joints of the rhythmic actions "
          f"{','.join(f'a{a:02d}' for a in RHYTHMIC_ACTIONS)} (and of every BVH clip) of "
          "1 - var(wave - oscillators) / var(wave), wave = the demonstration less its running median over one "
          f"period, band-passed {RHYTHM_BAND_HZ[0]}-{RHYTHM_BAND_HZ[1]} Hz (zero phase)")
    print("params: fitted numbers per joint model (metrics.md); samples: valid samples per joint")
    print("beyond: how far the motion played at 100 Hz leaves the range the performer showed (% of the joint's "
          "range; p95 and max over the trajectories); over-speed: share of its ticks faster than the robot "
          "joint's speed limit (the safety layer clamps them); held beyond: the same for the motions with a "
          "loop, played by the player with the loop held 10 s (the last 5 s; p95 and max over their trajectories)")
    from core.run_context import describe, run_context

    context = run_context()
    print(f"\nwall time {_dur(wall)} ({args.jobs} jobs); {describe(context)}")
    if args.json:
        from core.io.atomic import atomic_write_text

        doc = {"dataset": [str(Path(d).resolve()) for d in args.data_dir], "subjects": subj, "actions": acts,
               "joints": joints, "robot": args.robot, "seed": args.seed, "settings": settings,
               "tuned_subjects": list(TUNED_SUBJECTS), "run": context, "rows": rows, "rows_heldout": rows_held,
               "paper": paper, "wall_time_s": wall, "trajectories": results}
        atomic_write_text(args.json, json.dumps(doc, indent=1, default=_json_default))
        print(f"wrote {args.json}")
    return 0


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.bool_):
        return bool(value)
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")
