"""Live envelope-to-joint latency: from an input block to the command reaching the safety layer.

Path (what ``show --envelope-live`` runs): a live input hands 10 ms blocks
(16 kHz, a synthesised syllable rhythm, :class:`~core.sound.inputs.FileInput`
at the file's pace, standing in for a microphone) to
:class:`~core.sound.envelope.LiveEnvelope`, which puts the joint's angle into
the ``LiveTargets`` box of a real threaded
:class:`~core.playback.engine.PlaybackEngine` (100 Hz, arrival-synced as
``mirror`` runs it, mirror mode) and wakes it. A probe sink, called by the
safety layer right after its checks, records for the first command carrying
each new box sample ``time.monotonic() - block time`` (the block time: when
the input handed it over). Every command that carried a new sample is
counted; a block superseded by the next before any tick took it has no
command of its own (the report gives blocks and commands).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from core.playback.engine import PlaybackEngine
from core.playback.sink import SinkStatus
from core.playback.targets import LiveTargets
from core.robot import load_profile
from core.sound.envelope import EnvelopeMapping, LiveEnvelope
from core.sound.inputs import FileInput


class _Probe:
    name = "probe"

    def __init__(self, live: LiveTargets):
        self.live = live
        self.last_seq = 0
        self.latencies: list[float] = []

    def open(self) -> None: ...
    def close(self) -> None: ...
    def torque_off(self) -> None: ...

    def status(self) -> SinkStatus:
        return SinkStatus(True, True, None, [])

    def write(self, targets_deg, t) -> None:
        s = self.live.latest()
        if s is not None and s.seq != self.last_seq:
            now = time.monotonic()
            self.latencies.append(now - s.timestamp)
            self.last_seq = s.seq


def syllables(path: Path, seconds: float, samplerate: int = 16000) -> Path:
    """Bursts of voiced sound at 4 syllables per second with varying loudness (speech-like envelope)."""
    import soundfile as sf

    rng = np.random.default_rng(0)
    t = np.arange(int(seconds * samplerate)) / samplerate
    env = np.clip(np.sin(2 * np.pi * 4 * t), 0, None) * rng.uniform(0.2, 1.0, int(seconds * 4) + 1)[(t * 4).astype(int)]
    x = 0.3 * env * np.sin(2 * np.pi * 180 * t) * (1 + 0.5 * np.sin(2 * np.pi * 900 * t))
    sf.write(str(path), x.astype(np.float32), samplerate)
    return path


def measure_envelope_latency(seconds: float = 20.0) -> dict:
    profile = load_profile("bioloid")
    n = len(profile.joints)
    live = LiveTargets(n)
    probe = _Probe(live)
    engine = PlaybackEngine(profile, [probe], rate_hz=100.0, arrival_sync=True).start()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            src = FileInput(syllables(Path(tmp) / "syl.wav", seconds), block_frames=160, realtime=True)
            env = LiveEnvelope.for_profile(live, profile, EnvelopeMapping("l_elbow", gain_deg=150.0, max_deg=40.0),
                                           src.samplerate, on_put=engine.notify_arrival)
            src.add_listener(env.listener)
            engine.mirror(live).result(5)
            src.start()
            src.join(seconds * 3 + 10)
            time.sleep(0.1)
    finally:
        engine.shutdown()
    lat = np.array(probe.latencies) * 1e3
    return {"blocks": src.blocks, "commands": int(len(lat)), "block_ms": 10.0, "rate_hz": 100.0,
            "p50_ms": float(np.percentile(lat, 50)), "p99_ms": float(np.percentile(lat, 99)),
            "max_ms": float(lat.max()), "realtime": engine.state.realtime}
