"""``python -m core bench sound [--json OUT]``: sync, envelope latency and voice "stop" figures.

* sync: motion-to-audio offset over a 5-minute show with the WAV-file output
  (:mod:`core.sound.bench_sync`, simulated clocks, faster than real time);
* envelope: live envelope-to-joint latency, input block to the command reaching
  the safety layer (:mod:`core.sound.bench_envelope`);
* voice: "stop" spotted in synthesised speech (:mod:`core.sound.bench_voice`).

``--json OUT`` writes exactly ``sync_max_offset_ms, sync_drift_ms,
envelope_latency_p99_ms, stop_detection_pct, stop_latency_ms_median,
false_alarms_per_10min`` (null for a part not run with ``--only``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from core.io.atomic import atomic_write_bytes

PARTS = ("sync", "envelope", "voice")
KEYS = ("sync_max_offset_ms", "sync_drift_ms", "envelope_latency_p99_ms", "stop_detection_pct",
        "stop_latency_ms_median", "false_alarms_per_10min")


def add_sound_bench_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the figures as JSON")
    parser.add_argument("--only", default=",".join(PARTS), help=f"comma-separated parts of {PARTS} (default all)")
    parser.add_argument("--seconds", type=float, default=300.0, help="length of the sync show (default 300 s)")
    parser.add_argument("--drift-ppm", type=float, default=100.0,
                        help="sound card clock error against the host's (default +100 ppm)")
    parser.add_argument("--utterances", type=int, default=60, help="'stop' utterances (default 60)")
    parser.add_argument("--negative-minutes", type=float, default=10.0,
                        help="minutes of speech without the keyword, and of noise, for false alarms (default 10)")


def run_sound_bench(args: argparse.Namespace) -> int:
    parts = [p.strip() for p in args.only.split(",") if p.strip()]
    bad = [p for p in parts if p not in PARTS]
    if bad:
        print(f"error: --only: unknown part {bad[0]!r} (parts: {', '.join(PARTS)})")
        return 2
    figures: dict[str, float | None] = {k: None for k in KEYS}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average {load:.2f}, "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    if "sync" in parts:
        from core.sound.bench_sync import measure_sync

        t0 = time.perf_counter()
        follow = measure_sync(args.seconds, args.drift_ppm)
        took = time.perf_counter() - t0
        free = measure_sync(args.seconds, args.drift_ppm, follow=False)
        figures["sync_max_offset_ms"] = round(follow["max_abs_ms"], 3)
        figures["sync_drift_ms"] = round(follow["drift_ms"], 3)
        print(f"sync ({args.seconds:g} s show, WAV output, device clock {args.drift_ppm:+g} ppm, 100 Hz engine, "
              f"{follow['samples']} commands, ran in {took:.1f} s): offset max {follow['max_abs_ms']:.2f} ms, "
              f"median {follow['p50_abs_ms']:.2f} ms, drift {follow['drift_ms']:+.2f} ms (target <= 10 ms)")
        print(f"  with this machine's wall-clock stalls inside ticks (no real-time priority): offset max "
              f"{follow['max_abs_wall_ms']:.2f} ms")
        print(f"  baseline, motion on the engine's clock: offset max {free['max_abs_ms']:.2f} ms, "
              f"drift {free['drift_ms']:+.2f} ms")
    if "envelope" in parts:
        from core.sound.bench_envelope import measure_envelope_latency

        env = measure_envelope_latency()
        figures["envelope_latency_p99_ms"] = round(env["p99_ms"], 3)
        print(f"envelope -> joint, live ({env['blocks']} input blocks of {env['block_ms']:.1f} ms, "
              f"{env['commands']} commands carrying a new one, engine {env['rate_hz']:g} Hz arrival-synced, "
              f"real-time scheduling {env['realtime']}): latency p50 {env['p50_ms']:.2f} ms, p99 {env['p99_ms']:.2f} ms, "
              f"max {env['max_ms']:.2f} ms (target p99 <= 30 ms)")
    if "voice" in parts:
        from core.sound.bench_voice import measure_voice

        v = measure_voice(args.utterances, args.negative_minutes)
        figures["stop_detection_pct"] = round(v["detection_pct"], 2)
        figures["stop_latency_ms_median"] = round(v["latency_ms_median"], 1)
        figures["false_alarms_per_10min"] = round(v["false_alarms_per_10min"], 2)
        print(f"voice 'stop' ({v['utterances']} utterances, {len(v['voices'])} voices, speeds {v['speeds']}, "
              f"noise SNR {v['snrs']} dB): detected {v['detected']}/{v['utterances']} "
              f"({v['detection_pct']:.1f} %, target >= 95 %), latency from the end of the word median "
              f"{v['latency_ms_median']:.0f} ms (target <= 500), false alarms {v['false_alarms']} in "
              f"{v['negative_minutes']:.1f} min of speech and noise = {v['false_alarms_per_10min']:.2f} per 10 min "
              f"(target <= 1)")
    if args.json is not None:
        atomic_write_bytes(args.json, (json.dumps(figures, indent=1) + "\n").encode())
        print(f"wrote {args.json}")
    return 0
