"""Motion-to-audio offset over a long show, on the product's path, faster than real time.

What runs: the :class:`~core.playback.engine.PlaybackEngine` (stepped mode:
the same tick code, its safety layer, without its thread) plays a learned
motion through :func:`~core.sound.sync.play_with_sound` onto the
:class:`~core.sound.outputs.WavFileOutput`, exactly as ``show`` does, writing
the whole soundtrack into a WAV file. Only the clocks are simulated, so five
minutes take seconds:

* the host clock (the engine's ``time.monotonic``) advances one period per
  tick plus a random lateness (uniform 0-2 ms: a loaded machine's wake-up);
* the device's sample clock runs ``drift_ppm`` fast against the host
  (sound-card crystals: up to +-100 ppm, i.e. 30 ms over five minutes);
* the output's "audio callback" (``pump``) runs once per block (1024 frames
  at 48 kHz, 21.3 ms, on the device's clock) plus a random lateness (0-4 ms).

Measured at every command that reaches the sink (after the safety layer):
offset = the motion time the command was computed for (the seconds fed to the
motion's player) minus the sound position being heard at that instant
(frames the modelled DAC has played, including its 2-block buffer latency),
the instant being the tick's host time plus the real (wall-clock) time the
tick took up to that write, counted in the engine thread's CPU time (the
loop at real-time priority is not preempted by other processes; on a loaded
machine without it, a descheduled tick delays its commands by the stall: that
wall-clock figure is reported beside, ``max_abs_wall_ms``). Drift = the slope of a line fitted to the offset
over the show, times its length. The same run with the motion on the engine's
clock (no following) is the baseline.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from core.playback.engine import PlaybackEngine
from core.robot import load_profile
from core.sound.outputs import WavFileOutput
from core.sound.soundtrack import Soundtrack
from core.sound.sync import play_with_sound
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart


def show_motion(profile) -> LearnedMotion:
    """A 4-second dance on the arms and head (goal changes and two rhythms), looping through the show."""
    names = [n for n in ("r_shoulder_roll", "l_shoulder_roll", "r_elbow", "head_pan") if n in profile.joint_names]
    joints = []
    for i, name in enumerate(names):
        joints.append(JointModel(name, DiscretePart(0.0, [0.0, 2.0], [20.0 + 5 * i, -10.0]),
                                 RhythmicPart([1.0, 2.0], [0.0, 0.5 * i], [0.0], [[15.0], [5.0]])))
    return LearnedMotion(tuple(joints), omega=2 * np.pi / 2.0, duration=4.0, meta={"name": "bench dance"})


def click_track(path: Path, seconds: float, samplerate: int = 48000) -> Path:
    """A stereo click every half second over a low hum: the show's soundtrack (16-bit WAV)."""
    import soundfile as sf

    with sf.SoundFile(str(path), "w", samplerate=samplerate, channels=2, subtype="PCM_16") as f:
        block = samplerate
        for k in range(int(np.ceil(seconds))):
            n = min(block, int(seconds * samplerate) - k * block)
            t = (k * block + np.arange(n)) / samplerate
            x = 0.05 * np.sin(2 * np.pi * 110 * t)
            x[(np.arange(n) + k * block) % (samplerate // 2) < 200] = 0.8
            f.write(np.stack([x, x], axis=1).astype(np.float32))
    return path


class _ProbeSink:
    """A sink recording, per write, the motion time and the sound being heard then."""

    name = "probe"

    def __init__(self, n: int):
        self.n = n
        self.samples: list[tuple[float, float]] = []
        self.wall: list[float] = []
        self.tick_cpu = 0.0
        self.player = None
        self.output: WavFileOutput | None = None
        self.sr = 1
        self.tick_host = 0.0
        self.tick_wall = 0.0
        self.device = None

    def open(self) -> None: ...
    def close(self) -> None: ...
    def torque_off(self) -> None: ...

    def status(self):
        from core.playback.sink import SinkStatus
        return SinkStatus(True, True, None, [])

    def write(self, targets_deg, t) -> None:
        if self.player is None or self.output is None or self.output._dev_t0 is None:
            return
        host_now = self.tick_host + (time.thread_time() - self.tick_cpu)
        host_wall = self.tick_host + (time.perf_counter() - self.tick_wall)
        heard = self.output.consumed_frames(self.device(host_now)) / self.sr
        if heard > 0:
            self.samples.append((host_now, self.player.motion_elapsed - heard))
            self.wall.append(self.player.motion_elapsed - self.output.consumed_frames(self.device(host_wall)) / self.sr)


def measure_sync(seconds: float = 300.0, drift_ppm: float = 100.0, rate_hz: float = 100.0, follow: bool = True,
                 seed: int = 0, workdir: Path | None = None) -> dict:
    """Run a show of ``seconds`` and return offsets (ms): ``max_abs``, ``drift``, ``p50_abs``, ``samples``."""
    rng = np.random.default_rng(seed)
    profile = load_profile("bioloid")
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        tmp = Path(tmp)
        sound = Soundtrack.from_file(click_track(tmp / "show.wav", seconds + 1.0))
        host = [1000.0]
        drift = 1.0 + drift_ppm * 1e-6
        device = lambda h: h * drift            # noqa: E731 - the device's clock as a function of host time
        out = WavFileOutput(tmp / "heard.wav", block_frames=1024, buffer_blocks=2, host_clock=lambda: host[0],
                            device_clock=lambda: device(host[0]), paced=False)
        probe = _ProbeSink(len(profile.joints))
        probe.device, probe.sr = device, sound.info.samplerate
        engine = PlaybackEngine(profile, [probe], rate_hz=rate_hz, realtime=False, engine_watchdog=None)
        engine.start_stepped()
        play_with_sound(engine, show_motion(profile), sound if follow else None, out if follow else None,
                        clock=lambda: host[0], on_warning=lambda _w: None)
        engine.tick_once()
        player = engine._source.player
        if not follow:   # the baseline: the same sound started with the motion, the motion on the engine's clock
            out.start(sound)
        probe.player, probe.output = player, out
        block_dev = out.block_frames / sound.info.samplerate
        next_pump_dev = device(host[0])
        next_pump_host = host[0]
        period = 1.0 / rate_hz
        t_tick = host[0]
        for _ in range(int(seconds * rate_hz)):
            t_tick += period
            wake = t_tick + rng.uniform(0.0, 0.002)
            # the audio callbacks (each due once per device block, a little late) that run before this tick
            while next_pump_host <= wake:
                host[0] = next_pump_host
                out.pump(host[0])
                next_pump_dev += block_dev
                next_pump_host = max(host[0], next_pump_dev / drift + rng.uniform(0.0, 0.004))
            host[0] = wake
            probe.tick_host, probe.tick_wall, probe.tick_cpu = wake, time.perf_counter(), time.thread_time()
            engine.tick_once()
        engine.shutdown()
        out.close()
    t, off = np.array(probe.samples).T
    slope = np.polyfit(t - t[0], off, 1)[0]
    return {"max_abs_ms": float(np.max(np.abs(off)) * 1e3), "drift_ms": float(slope * (t[-1] - t[0]) * 1e3),
            "p50_abs_ms": float(np.median(np.abs(off)) * 1e3), "samples": int(len(off)),
            "max_abs_wall_ms": float(np.max(np.abs(probe.wall)) * 1e3),
            "seconds": float(t[-1] - t[0])}
