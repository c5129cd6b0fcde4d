"""``python -m core train INPUT -o MOTION.json``: learn one clip as a UPG network motion.

INPUT is a skeleton file (MSR text, BVH, skeleton CSV; read by
``core.io.formats.load_skeleton``) or ``demo://``. The clip goes through the
capture pipeline (angles, glitch repair, retargeting to the robot), then the
chosen learner fits every joint that has valid samples. Per-joint NRMSE% (of
the integrated rollout, metrics.md) and the training time are printed. The
motion JSON is written atomically; ``-o LIB::NAME`` stores it in a motion
library instead (created if missing).
"""

from __future__ import annotations

import argparse
import time


def register(subparsers: argparse._SubParsersAction) -> None:
    from core.optim.base import learners

    p = subparsers.add_parser("train", help="learn a motion (UPG network) from one recording",
                              description=__doc__.splitlines()[0].split(": ", 1)[1],
                              epilog="Learners, settings and benchmark figures: docs/learning.md.")
    p.add_argument("input", metavar="INPUT", help="skeleton file (MSR .txt, .bvh, skeleton .csv) or demo://")
    p.add_argument("--optimizer", default="fast", choices=sorted(learners()), help="learner (default: fast)")
    p.add_argument("--robot", default="bioloid", metavar="bioloid|PATH", help="robot profile (default: bioloid)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("-o", "--output", required=True, metavar="MOTION.json|LIB::NAME",
                   help="motion JSON file to write, or LIB::NAME to store in a motion library")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from core.capture.pipeline import clip_to_robot
    from core.io.atomic import atomic_write_text
    from core.optim.base import fit
    from core.optim.data import load_skeleton_file
    from core.optim.metrics import score_motion
    from core.optim.threads import limit_blas_threads
    from core.robot import load_profile

    limit_blas_threads(1)
    profile = load_profile(args.robot)
    clip = load_skeleton_file(args.input)
    robot = clip_to_robot(clip, profile)
    t0 = time.perf_counter()
    motion = fit(robot, args.optimizer, seed=args.seed)
    elapsed = time.perf_counter() - t0
    scores = score_motion(motion, robot)
    motion.meta["robot_profile"] = profile.name
    motion.meta["metrics"] = {
        "nrmse_mean": float(sum(s.nrmse for s in scores) / len(scores)) if scores else None,
        "converged_share": float(sum(s.converged for s in scores) / len(scores)) if scores else None,
        "train_time_s": elapsed,
        **{f"nrmse_{s.joint}": float(s.nrmse) for s in scores},
    }
    print(f"{args.input}: {robot.n_frames} frames, {robot.duration:.2f} s; optimizer {args.optimizer}, "
          f"seed {args.seed}")
    for s in scores:
        print(f"  {s.joint:<20s} NRMSE {s.nrmse:6.2f} %  (range {s.range_deg:6.1f} deg)"
              f"{'' if s.converged else '  not converged'}")
    if not scores:
        print("  no joint moves by 10 degrees or more: nothing scored")
    print(f"trained {len(motion.joints)} joints in {elapsed * 1000:.0f} ms")
    if "::" in args.output:
        _save_to_library(args.output, motion, robot, clip)
    else:
        atomic_write_text(args.output, motion.to_json())
    print(f"wrote {args.output}")
    return 0


def _save_to_library(spec: str, motion, robot, clip) -> None:
    """Hook for ``-o LIB::NAME``: the motion library (``core.io.library``) stores model, data and metrics."""
    try:
        from core.io.library import save_motion_to_library
    except ImportError as exc:
        from core.errors import LibraryError

        raise LibraryError(f"cannot store in a library ({spec!r}): motion libraries are not available "
                           f"({exc}); write a JSON file with -o MOTION.json instead") from None
    from core.cli.library import say_waiting

    # Loaded, edited and saved under LIB's lock: a GUI or another command saving LIB meanwhile is not lost.
    save_motion_to_library(spec, motion, trajectories={"robot": robot}, clip=clip, on_wait=say_waiting)
