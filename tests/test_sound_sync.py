"""The motion follows its soundtrack's clock, through the engine and its safety layer (simulated clock)."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from core.playback.commands import PlaybackError
from core.playback.engine import PlaybackEngine
from core.playback.state import Mode
from core.robot import load_profile
from core.sound.outputs import WavFileOutput
from core.sound.soundtrack import Soundtrack
from core.sound.sync import SoundtrackPlayer, play_with_sound
from tests.sound_support import SimClock, write_tone
from tests.test_playback_engine import wave
from tests.test_playback_sinks import RecordingSink

PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)
RATE = 100.0


def stepped_engine(sink):
    return PlaybackEngine(PROFILE, [sink], rate_hz=RATE, realtime=False, engine_watchdog=None).start_stepped()


def run(engine, host, out, seconds, pump_every=3):
    """Tick the engine on the simulated host clock; the 'audio thread' pumps every few ticks."""
    for k in range(int(seconds * RATE)):
        host.t += 1.0 / RATE
        if k % pump_every == 0:
            out.pump(host.t)
        engine.tick_once()


def test_motion_time_follows_a_drifting_device_clock_and_the_wav_holds_the_sound(tmp_path):
    host = SimClock()
    drift = 2e-3     # a device running 0.2 % fast: 20 ms over 10 s (a real card is ~100 ppm)
    device = lambda: host.t * (1 + drift)          # noqa: E731
    snd = Soundtrack.from_file(write_tone(tmp_path / "tone.wav", seconds=12.0, samplerate=8000))
    out = WavFileOutput(tmp_path / "out.wav", block_frames=256, host_clock=host, device_clock=device, paced=False)
    sink = RecordingSink("rec", N)
    engine = stepped_engine(sink)
    fut = play_with_sound(engine, wave(), snd, out, loop=True, clock=host)
    engine.tick_once()
    fut.result(0)
    player = engine._source.player
    assert isinstance(player, SoundtrackPlayer) and engine.state.mode == Mode.PLAY
    offsets = []
    for _ in range(10):
        run(engine, host, out, 1.0)
        truth = out.consumed_frames() / snd.info.samplerate
        offsets.append(player.motion_elapsed - truth)
    # Free-running it would be 20 ms behind by now; following, within a tick and a pump interval.
    assert max(abs(o) for o in offsets) < 0.04
    assert abs(offsets[-1] - offsets[0]) < 0.02
    free = 10.0 * (1 + drift) - 10.0
    assert free > 0.015
    engine.stop()
    engine.tick_once()
    assert out.done                     # switched out: the sound stopped
    engine.shutdown()
    written, sr = sf.read(str(tmp_path / "out.wav"), dtype="float32")
    original, _ = sf.read(str(tmp_path / "tone.wav"), dtype="float32")
    assert sr == 8000 and 9 * sr < len(written) < len(original)
    assert np.allclose(written, original[:len(written)], atol=2e-4)   # the sound itself, from its start


def test_the_motion_waits_for_the_first_frame_heard_then_starts_with_it(tmp_path):
    host = SimClock()
    snd = Soundtrack.from_file(write_tone(tmp_path / "t.flac", seconds=2.0))
    out = WavFileOutput(tmp_path / "o.wav", host_clock=host, paced=False)
    engine = stepped_engine(RecordingSink("rec", N))
    play_with_sound(engine, wave(), snd, out, clock=host)
    for _ in range(5):                  # the output's thread has not run yet: the motion holds
        host.t += 0.01
        engine.tick_once()
    player = engine._source.player
    assert player.motion_elapsed == 0.0 and player.following
    out.pump(host.t)                    # the first block: heard after the buffer ahead of it (latency_s)
    for _ in range(int(out.latency_s * RATE)):
        host.t += 0.01
        engine.tick_once()
    assert player.motion_elapsed == 0.0
    for _ in range(10):
        host.t += 0.01
        out.pump(host.t)
        engine.tick_once()
    heard = out.consumed_frames() / snd.info.samplerate
    assert 0.05 < heard and player.motion_elapsed == pytest.approx(heard, abs=0.011)
    engine.shutdown()


def test_estop_stops_the_sound_and_tempo_is_refused_while_it_plays(tmp_path):
    host = SimClock()
    snd = Soundtrack.from_file(write_tone(tmp_path / "t.wav", seconds=5.0))
    out = WavFileOutput(tmp_path / "o.wav", host_clock=host, paced=False)
    engine = stepped_engine(RecordingSink("rec", N))
    play_with_sound(engine, wave(), snd, out, clock=host)
    run(engine, host, out, 0.5, pump_every=1)
    fut = engine.set_tempo(1.5)
    engine.tick_once()
    with pytest.raises(PlaybackError, match="tempo 1.5 refused: the motion follows its soundtrack"):
        fut.result(0)
    assert engine.state.tempo == 1.0
    engine.emergency_stop("test")
    engine.tick_once()
    assert engine.state.estop_latched and out.done
    engine.shutdown()


def test_a_missing_sound_plays_silently_with_a_warning(tmp_path):
    host = SimClock()
    warnings = []
    engine = stepped_engine(RecordingSink("rec", N))
    out = WavFileOutput(tmp_path / "o.wav", host_clock=host, paced=False)
    play_with_sound(engine, wave(), None, out, clock=host, on_warning=warnings.append)
    for _ in range(50):
        host.t += 0.01
        engine.tick_once()
    assert warnings == ["no soundtrack: the motion plays silently"]
    assert engine._source.player.motion_elapsed == pytest.approx(0.5)
    assert not (tmp_path / "o.wav").exists()
    fut = engine.set_tempo(1.5)       # no sound: tempo works as usual
    engine.tick_once()
    fut.result(0)
    engine.shutdown()


def test_real_time_wav_output_paces_itself_and_the_engine_follows(tmp_path):
    snd = Soundtrack.from_file(write_tone(tmp_path / "t.wav", seconds=0.6))
    out = WavFileOutput(tmp_path / "o.wav")
    sink = RecordingSink("rec", N)
    engine = PlaybackEngine(PROFILE, [sink], rate_hz=RATE, realtime=False).start()
    try:
        play_with_sound(engine, wave(), snd, out).result(5)
        player = engine._source.player
        assert engine.wait_until(lambda s: out.done and not player.following, timeout=30)
        assert player.motion_elapsed > 0.5 and engine.state.mode == Mode.PLAY
    finally:
        engine.shutdown()
    assert sf.info(str(tmp_path / "o.wav")).frames == snd.info.frames


def test_the_engine_releases_a_switched_out_player_once_and_survives_a_failing_release():
    class Player:
        def __init__(self, fail=False):
            self.released, self.fail, self.finished = 0, fail, False

        def step(self, dt):
            return np.full(N, np.nan)

        def release(self):
            self.released += 1
            if self.fail:
                raise RuntimeError("boom")

    engine = stepped_engine(RecordingSink("rec", N))
    a, b = Player(), Player(fail=True)
    engine.play(a)
    engine.tick_once()
    engine.play(a)                     # the same player again: not released
    engine.tick_once()
    assert a.released == 0
    engine.play(b)
    engine.tick_once()
    assert a.released == 1
    engine.stop()                      # b's release raises: counted, the stop goes on
    engine.tick_once()
    assert b.released == 1 and engine.state.counters["source_errors"] == 1 and engine.state.mode == Mode.STOPPING
    engine.shutdown()
