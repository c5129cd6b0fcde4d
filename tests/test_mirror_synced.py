"""Arrival-synced engine: poses pull ticks forward, never closer than one period; and the mirror CLI."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from core.demo import DemoPerformer
from core.playback.engine import PlaybackEngine
from core.playback.sink import SinkStatus
from core.robot import load_profile
from core.sources import open_source
from core.sources.mirror import ENGAGED, Mirror

ROOT = Path(__file__).resolve().parent.parent


class TimedSink:
    name = "timed"

    def __init__(self):
        self.times: list[float] = []       # wall clock at write
        self.ticks: list[float] = []       # the engine's tick time passed to write
        self.lock = threading.Lock()

    def open(self): pass
    def torque_off(self): pass
    def close(self): pass
    def status(self): return SinkStatus(connected=True, torque_on=True)

    def write(self, targets, t):
        with self.lock:
            self.times.append(time.perf_counter())
            self.ticks.append(t)


def test_arrivals_pull_ticks_forward_but_never_closer_than_a_period():
    profile = load_profile("bioloid")
    sink = TimedSink()
    engine = PlaybackEngine(profile, [sink], rate_hz=100.0, watchdog_s=0.3, arrival_sync=True)
    source = open_source("udp://127.0.0.1:0")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    clip = DemoPerformer(seed=0, seconds=3, lost_rate=0.0, glitches=False).clip()
    engine.start()
    mirror = Mirror(source, profile, engine, engage_speed_dps=300.0, on_put=engine.notify_arrival, inline=True)
    try:
        mirror.start()
        for k in range(120):     # 2 s at 60 Hz: fewer ticks than the 100 Hz grid would make
            doc = {"seq": k, "joints": {n: clip.positions[k % clip.n_frames, j].tolist()
                                        for j, n in enumerate(clip.joint_set.joints)}}
            sock.sendto(json.dumps(doc).encode(), source.bound)
            time.sleep(1 / 60)
        assert mirror.clutch == ENGAGED
        arrival_ticks = engine.arrival_ticks
        with sink.lock:
            n_before = len(sink.ticks)
        # No input: the loop goes on ticking on its own (the watchdog keeps running), no arrivals.
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and len(sink.ticks) < n_before + 30:
            time.sleep(0.01)
        assert len(sink.ticks) >= n_before + 30
        assert engine.arrival_ticks == arrival_ticks
        assert engine.state.watchdog in ("hold", "easing")
    finally:
        mirror.stop()
        engine.shutdown()
        source.close()
        sock.close()
    times = np.array(sink.times)
    # Safety: ticks start never closer than one nominal period (the velocity clamp is per period).
    # Measured on the tick times the loop hands the sinks: the wall-clock time of the write itself
    # also carries the scheduling noise of the work done before it within the tick.
    assert np.diff(np.array(sink.ticks)).min() >= 0.01 - 1e-9
    assert arrival_ticks >= 60
    assert mirror.frames == 120 and source.hook_errors == 0 and source.stats().dropped_overflow == 0
    # ... on its grid: scheduled one nominal period apart (the tick times it hands the sinks).
    silent = np.diff(np.array(sink.ticks)[n_before + 1:])
    assert np.all(silent >= 0.01 - 1e-9)


def test_mirror_cli_and_help():
    r = subprocess.run([sys.executable, "-m", "core", "mirror", "--help"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "--source" in r.stdout and "--arrival-sync" in r.stdout
    pytest.importorskip("mujoco")
    # (The servo-emulator end-to-end run is in-process, in test_mirror.py.)
    r = subprocess.run([sys.executable, "-m", "core", "mirror", "--source", "demo://?seconds=3", "--sink", "mujoco",
                        "--seconds", "1.5", "--arrival-sync", "--rate", "150"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, (r.stdout + r.stderr)[-1500:]
    assert "mirroring demo://" in r.stdout and "no faults" in r.stdout
    frames = int(r.stdout.split("mirror: ")[1].split(" frames tracked")[0])
    assert frames >= 30
    r = subprocess.run([sys.executable, "-m", "core", "mirror", "--source", "udp://127.0.0.1:notaport",
                        "--sink", "mujoco", "--seconds", "1"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not a number" in r.stderr
