"""``python -m core train INPUT -o MOTION.json``: learn one clip as a UPG network motion.

INPUT is a skeleton file (MSR text, BVH, skeleton CSV; read by
``core.io.formats.load_skeleton``, with ``--joint-map`` and ``--up`` for BVH
rigs the name matching does not know, as for ``angles``) or ``demo://``. The
clip goes through the capture pipeline (angles, glitch repair, retargeting to
the robot), then the chosen learner fits every joint that has valid samples.
INPUT may also be ``LIB::NAME``, a motion of a library (its recording, as
``record -o LIB::NAME`` stores it; ``-o`` the same spec retrains it in place,
keeping its tags and sound), or a robot joint-angle CSV (``time`` plus robot joint columns,
what ``angles`` writes, perhaps edited by hand or exported from another tool):
it is learned as it is, without the capture pipeline. Per-joint NRMSE% (of
the integrated rollout, metrics.md) and the training time are printed. The
motion JSON is written atomically; ``-o LIB::NAME`` stores it in a motion
library instead (created if missing).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    from core.optim.base import learners

    p = subparsers.add_parser("train", help="learn a motion (UPG network) from one recording",
                              description=__doc__.splitlines()[0].split(": ", 1)[1],
                              epilog="Learners, settings and benchmark figures: docs/learning.md.")
    p.add_argument("input", metavar="INPUT",
                   help="skeleton file (MSR .txt, .bvh, skeleton .csv), demo://, LIB::NAME (a library motion's "
                        "recording), or a robot joint-angle .csv (what `angles` writes)")
    p.add_argument("--joint-map", metavar="FILE.toml", default=None,
                   help="BVH: which joint plays which role, lines like left_elbow = \"Elbow_Lft\" "
                        "(overrides the name matching; roles: docs/formats.md)")
    p.add_argument("--up", choices=("auto", "y", "z"), default="auto",
                   help="BVH: the file's up axis (default: detected from the pose; z for Blender exports)")
    p.add_argument("--optimizer", default="fast", choices=sorted(learners()), help="learner (default: fast)")
    p.add_argument("--robot", default="bioloid", metavar="bioloid|PATH", help="robot profile (default: bioloid)")
    from core.cli.play import in_range

    # numpy's default_rng refuses a negative seed only once the learner runs: refused here, before the work
    p.add_argument("--seed", type=int, default=0, action=in_range(0, math.inf), help="random seed, >= 0 (default: 0)")
    p.add_argument("-o", "--output", required=True, metavar="MOTION.json|LIB::NAME",
                   help="motion JSON file to write, or LIB::NAME to store in a motion library")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from core.capture.pipeline import clip_to_robot
    from core.errors import UPGError
    from core.io.atomic import atomic_write_text, output_folder_problem
    from core.io.library.transfer import is_library_spec, read_robot_angles_csv
    from core.io.trajectory_csv import is_joint_angle_csv
    from core.joint_roles import load_joint_map
    from core.optim.base import LearnError, fit
    from core.optim.data import load_skeleton_file
    from core.optim.metrics import score_motion
    from core.optim.threads import limit_blas_threads
    from core.robot import load_profile
    from core.upg.sections import describe_sections

    limit_blas_threads(1)
    # checked before the work: a learner may take minutes
    if "::" in args.output:
        check_library_output(args.output)
    else:
        if Path(args.output).suffix.lower() != ".json":
            raise UPGError(f"{args.output}: a motion is written as JSON (OUT.json) or into a library (LIB::NAME)")
        problem = output_folder_problem(args.output)
        if problem:
            raise UPGError(f"{args.output}: cannot write the motion: {problem}")
    profile = load_profile(args.robot)
    if is_library_spec(args.input):
        if args.joint_map or args.up != "auto":
            raise UPGError(f"{args.input}: --joint-map and --up apply to skeleton files; a library motion's "
                           "recording was mapped when it was added")
        clip, robot = _library_input(args.input, profile)
    elif is_joint_angle_csv(args.input):
        if args.joint_map or args.up != "auto":
            raise UPGError(f"{args.input}: --joint-map and --up apply to skeleton recordings, not to joint angles")
        clip, robot = None, read_robot_angles_csv(args.input, profile)
    else:
        joint_map = load_joint_map(args.joint_map) if args.joint_map else None
        clip = load_skeleton_file(args.input, joint_map=joint_map, up=args.up)
        robot = clip_to_robot(clip, profile)
    t0 = time.perf_counter()
    try:
        motion = fit(robot, args.optimizer, seed=args.seed)
    except LearnError:
        raise
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        # What bench learn counts as a failed trial: here a clear error, not a traceback.
        raise LearnError(f"{args.input}: the {args.optimizer} learner failed on this clip ({exc})") from None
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
    print(f"  sections: {describe_sections(motion)}"
          + ("; play --sustain S holds it" if motion.has_loop else ""))
    if "::" in args.output:
        _save_to_library(args.output, motion, robot, clip)
    else:
        atomic_write_text(args.output, motion.to_json())
    print(f"wrote {args.output}")
    return 0


def check_library_output(spec: str) -> None:
    """Refuse an ``-o LIB::NAME`` the trained motion could not be stored in, before the training.

    A malformed spec or motion name, a missing or read-only folder, or an existing LIB that is not a
    readable library would otherwise fail only after the learner's seconds or minutes. Reads only:
    nothing on disk changes. (The save loads LIB again under its lock: another program may change it
    meanwhile, and that load still decides.)
    """
    from core.errors import LibraryError
    from core.io.atomic import output_folder_problem
    from core.io.library.library import Library
    from core.io.library.motion import name_problem
    from core.io.library.transfer import parse_spec

    path, name = parse_spec(spec)
    problem = name_problem(name)
    if problem:
        raise LibraryError(f"{spec}: the motion name {problem}")
    problem = output_folder_problem(path)
    if problem:
        raise LibraryError(f"{spec}: cannot store the motion: {problem}")
    if path.exists():
        if not path.is_file():
            raise LibraryError(f"{spec}: {str(path)!r} is not a library file")
        Library.load(path)      # a damaged library raises LibraryError naming it


def _library_input(spec: str, profile):
    """INPUT ``LIB::NAME``: (the motion's recording or None, the robot angles to learn).

    The recording goes through the capture pipeline as a file would; a motion without one
    (robot angles imported alone) is learned from its stored robot angles.
    """
    from core.capture.pipeline import clip_to_robot
    from core.errors import UPGError
    from core.io.library.transfer import load_library_motion

    library, name = load_library_motion(spec)
    motion = library.get(name)
    if motion.recording is not None and motion.recording.n_frames > 0:
        return motion.recording, clip_to_robot(motion.recording, profile)
    robot = motion.trajectories.get("robot")
    if robot is None or robot.n_frames < 2:
        raise UPGError(f"{spec}: the motion has no recording and no robot angles to learn from")
    unknown = [j for j in robot.joints if j not in profile.joint_names]
    if unknown:
        raise UPGError(f"{spec}: its robot angles are for other joints ({', '.join(unknown)}) than robot "
                       f"{profile.name!r} has")
    return None, robot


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
