"""``python -m core bench library``: save/load cost and file size of a show-sized library.

Builds a library from real MSR recordings (raw frames plus human angles), then
times ``Library.save`` (encode, verify, atomic write with fsync and backup),
``Library.load`` (read, checksums, validation) and an autosave chunk write.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from core.io.library.autosave import RecordingAutosaver
from core.io.library.library import Library
from core.io.library.transfer import import_recording

_DEFAULT_DATA = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "msr_action3d"


def add_library_bench_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, default=_DEFAULT_DATA, help="folder of MSR *_skeleton3D.txt files")
    parser.add_argument("--motions", type=int, default=20, help="recordings in the library (default 20)")
    parser.add_argument("--repeats", type=int, default=5, help="timed saves and loads (median reported)")


def _median_s(work, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        work()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run_library_bench(args: argparse.Namespace) -> int:
    files = sorted(Path(args.data).glob("*_skeleton3D.txt"))
    if not files:
        print(f"error: no MSR recordings in {args.data}")
        return 2
    picked = files[:: max(1, len(files) // args.motions)][: args.motions]
    lib = Library()
    for f in picked:
        import_recording(lib, f)
    frames = sum(m.n_frames for m in lib)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.upglib"
        lib.save(path)
        save_s = _median_s(lambda: lib.save(path), args.repeats)
        load_s = _median_s(lambda: Library.load(path), args.repeats)
        size = path.stat().st_size
        clip = lib.get(lib.names()[0]).recording
        saver = RecordingAutosaver(Path(tmp) / "autosave", clip.joint_set, interval_s=3600)

        def chunk():
            base = saver.n_frames
            for i in range(60):  # two seconds of 30 fps frames
                saver.append_arrays(base + i / 30.0 + 1.0, clip.positions[i % clip.n_frames],
                                    clip.valid[i % clip.n_frames])
            saver.flush()

        chunk_s = _median_s(chunk, args.repeats)
        saver.discard()
    print(f"library: {len(lib)} motions, {frames} frames (recording + human angles each)")
    print(f"file size: {size / 1024:.0f} KiB ({size / frames:.0f} bytes per frame)")
    print(f"save (encode + verify + atomic write, fsync, backup): {save_s * 1000:.0f} ms")
    print(f"load (read + checksums + validation): {load_s * 1000:.0f} ms")
    print(f"autosave chunk (60 Kinect v1 frames): {chunk_s * 1000:.1f} ms")
    return 0
