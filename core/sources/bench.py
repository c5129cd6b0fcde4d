"""``python -m core bench mirror``: packet arrival -> servo Sync Write latency, and sustained input rate.

The whole chain runs for real: JSON datagrams over 127.0.0.1 -> ``udp://``
source -> :class:`~core.sources.mirror.Mirror` (live angles, retargeting) ->
``LiveTargets`` -> :class:`~core.playback.engine.PlaybackEngine` (mirror
mode, safety layer) -> :class:`~core.io.dynamixel.sink.DynamixelSink`
(``dynamixel_sdk``) -> :class:`~core.io.dynamixel.emulator.ServoEmulator` on
a pty.

Matching: every pose the mirror puts gets the box's sequence number and the
arrival time of the datagram it came from; the engine thread's reads of the
box are logged with the sequence they saw; the emulator logs each Sync Write
with the time its last byte arrived. A datagram's latency is the time from
its arrival to the first Sync Write sent after the engine read its pose (or
a newer one: at 120 Hz input and 100 Hz ticks some poses are superseded
before any tick reads them). The engine ticks on a fixed 100 Hz grid, so the
latency includes the wait for the next tick (0 to 10 ms). The
arrival-synced engine (``PlaybackEngine(arrival_sync=True)``, ``mirror``'s default)
removes that wait; its tick-rate cap is ``mirror``'s ``--rate`` (``--synced-rate``,
default 100 Hz as ``mirror``). Every chain is built as ``mirror --sink
dynamixel:PTY`` builds it (see :class:`_Chain`), with and without real-time
priority for the engine. The sustained-rate runs use the last mode measured.
"""

from __future__ import annotations

import argparse
import json
import socket
import threading
import time

import numpy as np

SYNC_WRITE = 0x83


def add_mirror_bench_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--realtime", choices=("both", "on", "off"), default="both",
                        help="engine with real-time priority (as `mirror` asks), without, or both (default)")
    parser.add_argument("--rates", default="60,120", help="input rates for the latency runs, Hz (default 60,120)")
    parser.add_argument("--seconds", type=float, default=4.0, help="length of each latency run (default 4)")
    parser.add_argument("--flood-rates", default="120,240,480,960",
                        help="input rates tried for the sustained-rate test, Hz (default 120,240,480,960)")
    parser.add_argument("--flood-seconds", type=float, default=2.0, help="length of each sustained-rate run")
    parser.add_argument("--engine-rate", type=float, default=100.0, help="engine tick rate, Hz (default 100)")
    parser.add_argument("--synced-rate", type=float, default=100.0,
                        help="tick-rate cap of the arrival-synced engine, Hz (default 100, `mirror`'s --rate; "
                             "above the input rate every pose gets its own tick)")
    parser.add_argument("--mode", choices=("grid", "synced", "both"), default="both",
                        help="grid: the engine's fixed tick grid; synced: arrival-synced engine "
                             "(PlaybackEngine(arrival_sync=True)); both (default)")


def _logging_box(n_joints: int, engine_thread):
    from core.playback.targets import LiveTargets

    class LoggedLiveTargets(LiveTargets):
        """LiveTargets that logs puts (seq -> frame arrival) and the engine thread's reads."""

        def __init__(self, n):
            super().__init__(n)
            self.put_log: list[tuple[int, float]] = []
            self.read_log: list[tuple[float, int]] = []
            self.put_times: list[float] = []      # arrival -> put (source + tracker + retarget)

        def put(self, targets_deg, timestamp=None):
            ok = super().put(targets_deg, timestamp)
            s = super().latest()
            if ok and s is not None:
                self.put_log.append((s.seq, s.timestamp))
                self.put_times.append(time.monotonic() - s.timestamp)
            return ok

        def latest(self):
            s = super().latest()
            if s is not None and threading.current_thread() is engine_thread():
                self.read_log.append((time.monotonic(), s.seq))
            return s

    return LoggedLiveTargets(n_joints)


def _sender(addr, clip, rate_hz: float, seconds: float, seq0: int = 0) -> int:
    """Send demo frames as JSON datagrams on an absolute-deadline grid; returns how many were sent."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    names = clip.joint_set.joints
    payloads = [json.dumps({"seq": 0, "joint_set": clip.joint_set.name,
                            "joints": {n: clip.positions[i, j].tolist() for j, n in enumerate(names)}})
                for i in range(clip.n_frames)]
    n = int(round(rate_hz * seconds))
    t0 = time.perf_counter()
    try:
        for k in range(n):
            delay = t0 + k / rate_hz - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            text = payloads[k % len(payloads)].replace('"seq": 0', f'"seq": {seq0 + k}', 1)
            sock.sendto(text.encode(), addr)
    finally:
        sock.close()
    return n


class _Chain:
    """Emulator + the sink, engine and mirror that ``mirror --sink dynamixel:PTY`` builds, torn down together.

    The product's settings: :func:`core.cli.play.build_sink` (DynamixelSink, default timeouts and
    tick budget), the servos' factory return delay (500 us), ``mirror``'s watchdog (0.2 s) and
    clutch. The emulator runs in a process of its own (as real servos on their own
    hardware, not sharing this interpreter's lock), serving from a SCHED_FIFO thread where
    allowed (real servos are never late because the machine is busy).
    """

    def __init__(self, engine_rate: float, synced: bool = False, realtime: bool = True):
        from core.cli.play import build_sink
        from core.io.dynamixel.bench import EmulatorProcess
        from core.playback.engine import PlaybackEngine
        from core.robot import load_profile
        from core.sources.mirror import Mirror
        from core.sources.registry import open_source

        self.profile = load_profile("bioloid")
        self.emu = EmulatorProcess(1, list(self.profile.servo_ids))
        sink = build_sink(f"dynamixel:{self.emu.device_path}", self.profile)
        self.engine = PlaybackEngine(self.profile, [sink], rate_hz=engine_rate, watchdog_s=0.2,
                                     arrival_sync=synced, realtime=realtime)
        # The source's queue and the clutch's engage speed are `mirror`'s own defaults (the bench once used
        # a 1024-frame queue and a 300 deg/s engage); the measurement starts once the clutch has engaged.
        self.source = open_source("udp://127.0.0.1:0")
        self.engine.start()
        self.mirror = Mirror(self.source, self.profile, self.engine,
                             on_put=self.engine.notify_arrival if synced else None, inline=synced)
        self.mirror.live = _logging_box(len(self.profile.joints), lambda: self.engine.thread)
        self.mirror.start(engage=True)

    def close(self) -> None:
        self.mirror.stop()
        self.engine.shutdown()
        self.source.close()
        self.emu.close()

    def sync_writes(self, since: float) -> np.ndarray:
        """Arrival times (monotonic) of the Sync Writes the emulator got after ``since``, sorted."""
        return np.array(sorted(p.time for p in self.emu.packets() if p.instruction == SYNC_WRITE and p.time > since))


def _latencies(box, writes: np.ndarray, since: float) -> tuple[np.ndarray, np.ndarray]:
    """Arrival -> Sync Write, and engine read -> Sync Write, seconds, for every put after ``since``."""
    reads = np.array(box.read_log) if box.read_log else np.zeros((0, 2))
    out, bus = [], []
    for seq, arrival in box.put_log:
        if arrival < since:
            continue
        k = np.searchsorted(reads[:, 1], seq) if reads.size else 0   # read seqs never decrease
        if reads.size == 0 or k >= len(reads):
            continue
        j = np.searchsorted(writes, reads[k, 0])
        if j < len(writes):
            out.append(writes[j] - arrival)
            bus.append(writes[j] - reads[k, 0])
    return np.array(out), np.array(bus)


def _engage(chain, clip, rate: float, limit_s: float = 30.0) -> None:
    """Send the clip until the mirror's clutch has engaged (its ramp from the robot's pose caught up).

    Nothing is measured before: at `mirror`'s engage speed (45 deg/s) the ramp from rest takes seconds,
    and the poses on the way are the clutch's, not the chain's latency.
    """
    from core.sources.mirror import ENGAGED

    start = time.monotonic()
    seq = _sender(chain.source.bound, clip, rate, 1.0)
    while chain.mirror.clutch != ENGAGED:
        if time.monotonic() - start > limit_s:
            raise RuntimeError(f"the mirror's clutch did not engage within {limit_s:g} s")
        seq += _sender(chain.source.bound, clip, rate, 0.5, seq0=seq)    # seq keeps rising: none is out of order
    time.sleep(0.2)


def _latency_run(args, clip, rate: float, synced: bool, label: str, realtime: bool = True) -> None:
    chain = _Chain(args.synced_rate if synced else args.engine_rate, synced, realtime)
    try:
        _engage(chain, clip, rate)
        since = time.monotonic()
        sent = _sender(chain.source.bound, clip, rate, args.seconds, seq0=10 ** 6)
        time.sleep(0.1)
        writes = chain.sync_writes(since)
        lat, bus = _latencies(chain.mirror.live, writes, since)
        lat, bus = lat * 1e3, bus * 1e3
        put = np.array(chain.mirror.live.put_times[-len(lat):] if lat.size else [0.0]) * 1e3
        stats = chain.engine.final_stats()
        src = chain.source.stats()
        scheduling = chain.engine.state.realtime
        latched = chain.engine.state.estop_reason
    finally:
        chain.close()
    if lat.size == 0:
        print(f"  {label}, {rate:g} Hz: no latency samples (is the chain running?)")
        return
    p50, p99, mx = np.percentile(lat, 50), np.percentile(lat, 99), lat.max()
    print(f"  {label}, engine scheduling {scheduling}" + (f"; E-STOP: {latched}" if latched else ""))
    print(f"  {label}, input {rate:4.0f} Hz, {args.seconds:g} s: {sent} datagrams, {lat.size} poses matched; "
          f"arrival -> Sync Write p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {mx:.2f} ms "
          f"(target p99 <= 5 ms: {'met' if p99 <= 5 else 'NOT met'}); {stats.ticks} ticks, cost p50 "
          f"{stats.cost_p50_ms:.2f} ms p99 {stats.cost_p99_ms:.2f} ms, {stats.overruns} overruns; "
          f"source dropped {src.dropped}")
    print(f"      parts: arrival -> pose put (tracker, retarget) p50 {np.percentile(put, 50):.2f} / p99 "
          f"{np.percentile(put, 99):.2f} ms; engine read -> Sync Write on the bus p50 "
          f"{np.percentile(bus, 50):.2f} / p99 {np.percentile(bus, 99):.2f} ms"
          + ("" if synced else f"; the rest is the wait for the next tick of the {args.engine_rate:g} Hz grid"))


def run_mirror_bench(args: argparse.Namespace) -> int:
    from core.demo import DemoPerformer

    clip = DemoPerformer(seed=0, seconds=10.0, lost_rate=0.0, glitches=False).clip()
    rates = [float(r) for r in args.rates.split(",") if r.strip()]
    floods = [float(r) for r in args.flood_rates.split(",") if r.strip()]
    modes = {"grid": [False], "synced": [True], "both": [False, True]}[args.mode]
    import os

    realtimes = {"both": [True, False], "on": [True], "off": [False]}[args.realtime]
    print(f"mirror bench ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load average "
          f"{[round(x, 2) for x in os.getloadavg()]}): udp:// JSON -> mirror -> engine (fixed grid "
          f"{args.engine_rate:g} Hz, or arrival-synced up to {args.synced_rate:g} Hz, as `mirror`) -> the sink "
          f"`mirror --sink dynamixel:PTY` builds -> ServoEmulator (18 AX-12A, protocol 1.0, factory return delay)")
    for realtime in realtimes:
        for synced in modes:
            label = (f"arrival-synced engine (<= {args.synced_rate:g} Hz)" if synced
                     else f"fixed-grid engine ({args.engine_rate:g} Hz)")
            label += ", real-time priority" if realtime else ", normal priority"
            for rate in rates:
                _latency_run(args, clip, rate, synced, label, realtime)
    synced = modes[-1]
    best = 0.0
    for rate in floods:
        chain = _Chain(args.synced_rate if synced else args.engine_rate, synced, realtimes[0])
        try:
            _engage(chain, clip, 60.0)                              # the warm-up frames have landed
            before_src, before_mirror = chain.source.stats().received, chain.mirror.frames
            sent = _sender(chain.source.bound, clip, rate, args.flood_seconds, seq0=10 ** 6)
            time.sleep(0.3)
            got = chain.source.stats().received - before_src
            tracked = chain.mirror.frames - before_mirror
            dropped = chain.source.stats().dropped
        finally:
            chain.close()
        ok = got == sent and tracked == sent and dropped == 0
        best = rate if ok and rate > best else best
        print(f"  sustained {rate:5.0f} Hz for {args.flood_seconds:g} s: sent {sent}, received {got}, "
              f"tracked {tracked}, dropped {dropped}: {'no loss' if ok else 'LOSS'}")
    print(f"  highest input rate handled without loss: {best:g} frames/s (target >= 120: "
          f"{'met' if best >= 120 else 'NOT met'})")
    return 0
