"""``python -m core angles INPUT -o OUT.csv``: skeleton recording -> robot joint angles (CSV).

INPUT is a skeleton file (MSR text, BVH, skeleton CSV) or ``demo://`` (the
built-in demo performer). The output has a ``time`` column (seconds) and one
column per robot joint (degrees, inside the joint limits; joints that no human
angle drives hold their rest pose); lost samples that could not be repaired
are empty cells. One summary line goes to stdout.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from core.errors import UPGError
from core.io.formats import FORMATS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "angles", help="skeleton recording -> robot joint angles (CSV)",
        description=__doc__.splitlines()[0].split(": ", 1)[1],
        epilog="Angle conventions and the cleanup/smoothing steps: docs/angles.md.")
    p.add_argument("input", metavar="INPUT", help="skeleton file (MSR .txt, .bvh, skeleton .csv) or demo://")
    p.add_argument("--format", choices=FORMATS, default="auto", help="input format (default: auto)")
    p.add_argument("--joint-map", metavar="FILE.toml", default=None,
                   help="BVH: which joint plays which role, lines like left_elbow = \"Elbow_Lft\" "
                        "(overrides the name matching; roles: docs/formats.md)")
    p.add_argument("--up", choices=("auto", "y", "z"), default="auto",
                   help="BVH: the file's up axis (default: detected from the pose; z for Blender exports)")
    p.add_argument("--robot", default="bioloid", metavar="bioloid|PATH",
                   help="robot profile: built-in name or TOML file (default: bioloid)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv", help="trajectory CSV to write")
    p.add_argument("--human", action="store_true",
                   help="write the human angles (left_shoulder_pitch, ...) instead of the robot joints")
    p.add_argument("--method", choices=("chain", "geometric"), default=None,
                   help="chain (default for robot joints): solve the robot's arm chains (read from its profile and "
                        "MJCF) so its upper arms and forearms point where the person's do, continuous from frame to "
                        "frame; geometric: the paper's angles (Eq. 7-8) mapped joint by joint. With --human: the "
                        "paper's angles (default) or the human reference chain")
    p.add_argument("--no-repair", action="store_true", help="keep glitches and lost frames as they are")
    p.add_argument("--no-smooth", action="store_true", help="skip the zero-phase smoothing")
    p.add_argument("--cutoff", type=float, default=None, metavar="HZ",
                   help="cutoff of the zero-phase low-pass in Hz (default 4)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # Imported here so that every other ``python -m core`` command starts without scipy.
    from core.capture.filters import DEFAULT_CUTOFF_HZ
    from core.capture.pipeline import clip_to_angles, clip_to_robot
    from core.io.formats import load_skeleton
    from core.io.trajectory_csv import write_trajectory_csv
    from core.joint_roles import load_joint_map, require_roles
    from core.robot import load_profile

    if Path(args.output).suffix.lower() != ".csv":
        raise UPGError(f"{args.output}: angles are written as CSV; name the output OUT.csv")
    joint_map = load_joint_map(args.joint_map) if args.joint_map else None
    clip = load_skeleton(args.input, args.format, joint_map=joint_map, up=args.up)
    if clip.n_frames == 0:
        raise UPGError(f"{args.input}: no frames")
    require_roles(clip.joint_set, args.input)
    cutoff = DEFAULT_CUTOFF_HZ if args.cutoff is None else args.cutoff
    if not cutoff > 0:
        raise UPGError(f"--cutoff must be a positive frequency in Hz, got {args.cutoff}")
    # Robot joints: the profile's method unless asked (chain for the Bioloid); human angles: the paper's.
    method = args.method or ("geometric" if args.human else None)
    options = dict(smooth=not args.no_smooth, repair=not args.no_repair, cutoff_hz=cutoff, method=method)
    if args.human:
        out = clip_to_angles(clip, **options)
    else:
        profile = load_profile(args.robot)
        out = clip_to_robot(clip, profile, **options)
        # Joints no human angle drives hold their rest pose: a real target, so write it
        # (retarget marks them invalid, which the CSV would turn into empty cells).
        for k, source in enumerate(profile.source_map()):
            if source is None:
                out.valid[:, k] = True
    try:
        write_trajectory_csv(out, args.output)
    except OSError as exc:
        raise UPGError(f"{args.output}: cannot write ({exc.strerror or exc})") from None
    lost = int(clip.lost_frames.sum())
    repaired = int(out.meta.get("repaired_frames", 0))
    target = "human angles" if args.human else f"{len(out.joints)} {out.meta.get('robot', 'robot')} joints"
    target += f" ({out.meta.get('method', method)})"
    print(f"{args.input}: {clip.n_frames} frames, {clip.duration:.2f} s, {lost} lost, {repaired} repaired; "
          f"{target} -> {Path(args.output)}")
    return 0
