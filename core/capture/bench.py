"""``python -m core bench capture [FOLDER ...]``: retargeting quality and capture-layer speed.

Per folder of skeleton files (default: the built-in demo clip) it reports what
the product's batch path (:func:`core.capture.retarget.clips_to_robot`, the
profile's method unless ``--method``) makes of the recordings
(:mod:`core.capture.retarget_quality`): artefact frames (a robot arm joint
commanded faster than ``--servo-max-dps`` while the person's limbs turn slower
than half of it), clips with artefacts, the largest one-frame arm-joint jump,
and the direction error between the robot's and the person's upper arms and
forearms (median, p95; frames inside the joint limits).

Then speed, over every folder's clips:

* batch throughput of the same path, batched per folder, frames per second of
  this process's CPU time (unaffected by other processes on a busy machine)
  and of wall-clock time; the old human-angle rows for reference;
* the live path's per-frame latency (what ``mirror`` calls per frame:
  ``LiveRetargeter.update_list``, or ``LiveAngleTracker`` + ``retarget_frame``
  for the geometric method): median and p99, microseconds, every frame counted.

``--json OUT`` writes ``{"folders": [{"path", "clips", "frames",
"artefact_frames", "clips_with_artefacts", "max_jump_deg",
"direction_error_median_deg", "direction_error_p95_deg"}, ...],
"frames_per_s_batched", "live_us_median", "live_us_p99"}`` (plus the
machine's CPU count and load, the method and the wall-clock throughput).

Targets (issues 2 and 12): at least 100,000 frames/s batched, at most 50 us
per live frame; no artefact frames on the Bandai waves, at most 0.05 % on MSR.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import time
from pathlib import Path

import numpy as np

from core.capture.angles import clip_angles
from core.capture.pipeline import LiveAngleTracker, clips_to_angles
from core.capture.retarget import clips_to_robot
from core.capture.retarget_quality import AX12A_NO_LOAD_DPS, retarget_quality
from core.errors import InputFormatError
from core.io.atomic import atomic_write_text
from core.io.formats import load_skeleton
from core.robot import RobotProfile, load_profile
from core.skeleton import SkeletonClip
from core.trajectory import HUMAN_ANGLES

#: File patterns the bench picks up in a folder.
_PATTERNS = ("*_skeleton3D.txt", "*.bvh", "*.csv")


def add_capture_bench_args(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``bench capture``."""
    parser.add_argument("folders", nargs="*", metavar="FOLDER",
                        help="folders of skeleton files (MSR *_skeleton3D.txt, *.bvh, *.csv); default: the demo")
    parser.add_argument("--robot", default="bioloid", metavar="bioloid|PATH", help="robot profile (default: bioloid)")
    parser.add_argument("--method", choices=("chain", "geometric"), default=None,
                        help="retargeting method (default: the profile's, chain for the Bioloid)")
    parser.add_argument("--servo-max-dps", type=float, default=AX12A_NO_LOAD_DPS, metavar="DPS",
                        help=f"servo speed that marks an artefact (default {AX12A_NO_LOAD_DPS:g}, the AX-12A no-load)")
    parser.add_argument("--json", metavar="OUT", default=None, help="also write the figures to this JSON file")
    parser.add_argument("--min-seconds", type=float, default=0.5,
                        help="repeat each batch measurement until it has run this long (default 0.5)")
    parser.add_argument("--live-frames", type=int, default=5000,
                        help="frames fed through the live path (default 5000)")


def _load_folder(folder: Path) -> tuple[list[SkeletonClip], float]:
    files = sorted({p for pattern in _PATTERNS for p in folder.glob(pattern)})
    if not files:
        raise InputFormatError(f"no skeleton files ({', '.join(_PATTERNS)}) in the folder", folder)
    t0 = time.perf_counter()
    clips = [load_skeleton(p, "auto") for p in files]
    return clips, time.perf_counter() - t0


def _rate(clips: list[SkeletonClip], work, min_seconds: float) -> tuple[float, float]:
    """Frames per second of ``work(clips)`` over passes run for ``min_seconds``.

    Returns
    -------
    cpu_fps, wall_fps : float
        Frames over the median pass's CPU time of this process (what the
        work costs; unaffected by other processes on a busy machine) and over
        its wall-clock time.
    """
    frames = sum(c.n_frames for c in clips)
    work(clips)  # warm-up: lazy imports, filter design caches
    cpu, wall = [], []
    start = time.perf_counter()
    while True:
        c0, t0 = time.process_time(), time.perf_counter()
        work(clips)
        c1, t1 = time.process_time(), time.perf_counter()
        cpu.append(c1 - c0)
        wall.append(t1 - t0)
        if t1 - start >= min_seconds and len(cpu) >= 3:
            return frames / max(float(np.median(cpu)), 1e-9), frames / float(np.median(wall))


def run_capture_bench(args: argparse.Namespace) -> int:
    """Run the benchmark and print its figures; returns the exit code."""
    profile = load_profile(args.robot)
    method = args.method or profile.retarget_method
    if not args.servo_max_dps > 0:
        raise InputFormatError(f"--servo-max-dps must be positive, got {args.servo_max_dps}")
    sets: list[tuple[str, list[SkeletonClip]]] = []
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"capture bench: {profile.name}, method {method}; {os.cpu_count()} CPUs, load average {load:.1f}")
    if not args.folders:
        from core.demo import DemoPerformer

        sets.append(("demo://", [DemoPerformer(seed=0).clip()]))
    for name in args.folders:
        folder = Path(name)
        if not folder.is_dir():
            raise InputFormatError("not a folder", folder)
        clips, parse_s = _load_folder(folder)
        frames = sum(c.n_frames for c in clips)
        print(f"  {folder}: {len(clips)} files parsed in {parse_s:.2f} s ({frames / max(parse_s, 1e-9):,.0f} frames/s)")
        sets.append((str(folder), clips))
    report: dict = {"folders": [], "method": method, "robot": profile.name, "servo_max_dps": args.servo_max_dps,
                    "cpus": os.cpu_count(), "load_average": round(load, 2)}
    for where, clips in sets:
        robots = clips_to_robot(clips, profile, method=method)
        q = retarget_quality(clips, robots, profile, args.servo_max_dps)
        row = {"path": where, **q.as_dict()}
        report["folders"].append(row)
        share = 100.0 * q.artefact_frames / max(q.frames, 1)
        print(f"  {where}: {q.clips} clips, {q.frames} frames; artefact frames {q.artefact_frames} ({share:.3f} %) "
              f"in {q.clips_with_artefacts} clips; max one-frame jump {q.max_jump_deg:.1f} deg; direction error "
              f"median {q.direction_error_median_deg:.2f} deg, p95 {q.direction_error_p95_deg:.2f} deg")
    all_clips = [c for _, clips in sets for c in clips]
    frames = sum(c.n_frames for c in all_clips)
    print(f"  batch throughput over {frames} frames, frames/s:  CPU time     wall clock")
    by_folder = [clips for _, clips in sets]
    rows = [
        (f"clips_to_robot ({method}), batched per folder",
         lambda _: [clips_to_robot(cs, profile, method=method) for cs in by_folder]),
        ("human angles only (clip_angles), clip by clip", lambda cs: [clip_angles(c) for c in cs]),
        ("human angles pipeline, batched (clips_to_angles)", lambda _: [clips_to_angles(cs) for cs in by_folder]),
    ]
    rates = []
    for label, work in rows:
        rates.append(_rate(all_clips, work, args.min_seconds))
        print(f"    {label + ':':52s}{rates[-1][0]:12,.0f} {rates[-1][1]:12,.0f}")
    print("    (target >= 100,000 for clips_to_robot batched, parse excluded)")
    median, p99, cpu_p99, n = _live_latency(all_clips, args.live_frames, profile, method)
    print(f"  live path ({method}), {n} frames: median {median:.1f} us, p99 {p99:.1f} us "
          f"(wall clock; p99 of CPU time {cpu_p99:.1f} us)  (target <= 50)")
    report.update({"frames_per_s_batched": round(rates[0][0]), "frames_per_s_batched_wall": round(rates[0][1]),
                   "live_us_median": round(median, 2), "live_us_p99": round(p99, 2),
                   "live_us_p99_cpu": round(cpu_p99, 2)})
    if args.json:
        try:
            atomic_write_text(args.json, json.dumps(report, indent=2) + "\n")
        except OSError as exc:
            raise InputFormatError(f"cannot write ({exc.strerror or exc})", args.json) from None
        print(f"  figures -> {args.json}")
    return 0


def _live_latency(clips: list[SkeletonClip], n_frames: int, profile: RobotProfile,
                  method: str) -> tuple[float, float, float, int]:
    """Median and p99 wall-clock, and p99 CPU-time, microseconds per live frame (clips cycled).

    One frame is what ``mirror`` does per skeleton frame: the chain method's
    :class:`~core.capture.live_robot.LiveRetargeter` (solver, One Euro, speed
    bound), or the geometric :class:`LiveAngleTracker` then ``retarget_frame``.
    """
    from core.capture.live_robot import LiveRetargeter

    frames = []
    offset = 0.0
    while len(frames) < n_frames:
        for c in clips:
            for i in range(c.n_frames):
                frames.append((c.joint_set, float(c.times[i]) + offset, c.positions[i]))
            offset = frames[-1][1] + 1.0
            if len(frames) >= n_frames:
                break
    frames = frames[:n_frames]
    steps: dict[int, object] = {}
    for joint_set, _, _ in frames:
        if id(joint_set) in steps:
            continue
        if method == "chain" and profile.arms:
            steps[id(joint_set)] = LiveRetargeter(profile, joint_set).update_list
        else:
            tracker = LiveAngleTracker(joint_set)

            def step(t, positions, tracker=tracker):
                return profile.retarget_frame(dict(zip(HUMAN_ANGLES, tracker.update_list(t, positions))),
                                              method="geometric")
            steps[id(joint_set)] = step
    work = [(steps[id(js)], t, x) for js, t, x in frames]
    timings = np.empty(len(work))
    cpu_timings = np.empty(len(work))
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    gc_was_enabled = gc.isenabled()
    gc.disable()  # a collection pause is not the path's cost
    try:
        for k, (step, t, x) in enumerate(work):
            c0 = cpu_clock()
            t0 = clock()
            step(t, x)
            timings[k] = clock() - t0
            cpu_timings[k] = cpu_clock() - c0
    finally:
        if gc_was_enabled:
            gc.enable()
    us = timings / 1000.0
    return (float(np.median(us)), float(np.percentile(us, 99)), float(np.percentile(cpu_timings / 1000.0, 99)),
            len(work))
