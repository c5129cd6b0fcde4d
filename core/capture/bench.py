"""``python -m core bench capture [DATA_DIR]``: capture-layer speed.

Reports

* batch throughput in frames per second over every skeleton file of the
  folder (default: the built-in demo clip): raw angles only, the full
  recorded-clip pipeline (angles, repair, zero-phase smoothing) clip by clip
  and batched over the folder (:func:`clips_to_angles`), and the batched
  pipeline with file parsing included;
* the live path's per-frame latency (``LiveAngleTracker.update`` on one
  ``SkeletonFrame``: angles, glitch hold, One Euro filters): median and p99 in
  microseconds.

Targets (issue 2): at least 100,000 frames/s batch, at most 50 us per frame live.
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from pathlib import Path

import numpy as np

from core.capture.angles import clip_angles
from core.capture.pipeline import LiveAngleTracker, clip_to_angles, clips_to_angles
from core.errors import InputFormatError
from core.io.formats import load_skeleton
from core.skeleton import SkeletonClip

#: File patterns the bench picks up in a folder.
_PATTERNS = ("*_skeleton3D.txt", "*.bvh", "*.csv")


def add_capture_bench_args(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``bench capture``."""
    parser.add_argument("data_dir", nargs="?", default=None, metavar="DATA_DIR",
                        help="folder of skeleton files (MSR *_skeleton3D.txt, *.bvh, *.csv); default: the demo")
    parser.add_argument("--min-seconds", type=float, default=0.5,
                        help="repeat each batch measurement until it has run this long (default 0.5)")
    parser.add_argument("--live-frames", type=int, default=5000,
                        help="frames fed through the live tracker (default 5000)")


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
    if args.data_dir is None:
        from core.demo import DemoPerformer

        clips = [DemoPerformer(seed=0).clip()]
        where, parse_s = "built-in demo (DemoPerformer seed 0)", None
    else:
        folder = Path(args.data_dir)
        if not folder.is_dir():
            raise InputFormatError("not a folder", folder)
        clips, parse_s = _load_folder(folder)
        where = f"{folder} ({len(clips)} files)"
    frames = sum(c.n_frames for c in clips)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"capture bench: {where}, {frames} frames; {os.cpu_count()} CPUs, load average {load:.1f}")
    print("  batch throughput, frames/s:              CPU time     wall clock")
    rows = [
        ("raw angles only, clip by clip", lambda cs: [clip_angles(c) for c in cs]),
        ("full pipeline, clip by clip", lambda cs: [clip_to_angles(c) for c in cs]),
        ("full pipeline, batched (clips_to_angles)", clips_to_angles),
    ]
    full_cpu = full_wall = 0.0
    for label, work in rows:
        full_cpu, full_wall = _rate(clips, work, args.min_seconds)
        print(f"    {label + ':':42s}{full_cpu:12,.0f} {full_wall:12,.0f}")
    print("    (target >= 100,000 for the batched full pipeline, parse excluded)")
    if parse_s is not None:
        total = parse_s + frames / full_wall
        print(f"    parse + batched full pipeline (wall):     {frames / total:12,.0f}   "
              f"(parse alone {parse_s:.3f} s = {frames / parse_s:,.0f} frames/s)")
    median, p99, cpu_p99, n = _live_latency(clips, args.live_frames)
    print(f"  live LiveAngleTracker.update, {n} frames: median {median:.1f} us, p99 {p99:.1f} us "
          f"(wall clock; p99 of CPU time {cpu_p99:.1f} us)  (target <= 50)")
    return 0


def _live_latency(clips: list[SkeletonClip], n_frames: int) -> tuple[float, float, float, int]:
    """Median and p99 wall-clock, and p99 CPU-time, microseconds per ``update`` (clips cycled)."""
    frames = []
    offset = 0.0
    while len(frames) < n_frames:
        for c in clips:
            for i in range(c.n_frames):
                f = c.frame(i)
                f.time += offset
                frames.append(f)
            offset = frames[-1].time + 1.0
            if len(frames) >= n_frames:
                break
    frames = frames[:n_frames]
    trackers: dict[str, LiveAngleTracker] = {}
    for f in frames:
        if f.joint_set.name not in trackers:
            trackers[f.joint_set.name] = LiveAngleTracker(f.joint_set)
    pairs = [(trackers[f.joint_set.name], f) for f in frames]
    timings = np.empty(len(frames))
    cpu_timings = np.empty(len(frames))
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    gc_was_enabled = gc.isenabled()
    gc.disable()  # a collection pause is not the filter's cost
    try:
        for k, (tracker, f) in enumerate(pairs):
            c0 = cpu_clock()
            t0 = clock()
            tracker.update(f)
            timings[k] = clock() - t0
            cpu_timings[k] = cpu_clock() - c0
    finally:
        if gc_was_enabled:
            gc.enable()
    us = timings / 1000.0
    return (float(np.median(us)), float(np.percentile(us, 99)), float(np.percentile(cpu_timings / 1000.0, 99)),
            len(frames))
