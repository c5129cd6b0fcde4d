"""Audio-driven joints: envelope with attack/release, gain, offset, limits; from a file and live; always through
the safety layer."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from core.playback.engine import PlaybackEngine
from core.playback.targets import LiveTargets
from core.robot import load_profile
from core.sound.envelope import EnvelopeError, EnvelopeFollower, EnvelopeMapping, LiveEnvelope
from core.sound.inputs import FileInput
from core.sound.outputs import WavFileOutput
from core.sound.soundtrack import Soundtrack
from core.sound.sync import play_with_sound
from tests.sound_support import SimClock
from tests.test_playback_engine import wave
from tests.test_playback_sinks import RecordingSink

PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)
J = list(PROFILE.joint_names).index("l_elbow")
SR = 16000


def bursts(path, samplerate=SR):
    """Silence 0-0.5 s, a loud 500 Hz burst 0.5-1.0 s, silence 1.0-1.5 s, a quiet burst 1.5-2.0 s, silence."""
    t = np.arange(int(2.5 * samplerate)) / samplerate
    x = np.zeros_like(t)
    x[(t >= 0.5) & (t < 1.0)] = 0.5
    x[(t >= 1.5) & (t < 2.0)] = 0.05
    x *= np.sin(2 * np.pi * 500 * t)
    sf.write(str(path), x, samplerate)
    return path


def test_attack_release_gain_offset_and_limits():
    m = EnvelopeMapping("l_elbow", gain_deg=100.0, offset_deg=5.0, min_deg=0.0, max_deg=25.0,
                        attack_s=0.01, release_s=0.2)
    f = EnvelopeFollower(SR, m)
    x = np.zeros(SR)
    x[SR // 4: SR // 2] = 0.2 * np.sin(2 * np.pi * 1000 * np.arange(SR // 4) / SR)
    env = np.concatenate([f.process(x[i:i + 123]) for i in range(0, SR, 123)])   # odd blocks: hops carry over
    assert len(env) == 100
    rms = 0.2 / np.sqrt(2)
    assert env[:24].max() < 1e-3
    assert env[28] > 0.9 * rms                      # attack: up within a few hops
    assert env[55] > 0.5 * rms and env[55] < env[50]   # release: falls slowly
    assert np.all(m.angle(env) >= 0.0) and np.all(m.angle(env) <= 25.0)
    assert m.angle(0.0) == 5.0 and m.angle(1.0) == 25.0
    with pytest.raises(EnvelopeError, match="min_deg 10 > max_deg 0"):
        EnvelopeMapping("x", min_deg=10, max_deg=0)
    with pytest.raises(EnvelopeError, match="band"):
        EnvelopeFollower(8000, EnvelopeMapping("x", band_hz=(5000.0, 9000.0)))


def test_a_soundtracks_envelope_drives_a_joint_on_the_audio_clock_through_the_safety_layer(tmp_path):
    host = SimClock()
    snd = Soundtrack.from_file(bursts(tmp_path / "b.wav"))
    out = WavFileOutput(tmp_path / "o.wav", block_frames=160, buffer_blocks=1, host_clock=host, paced=False)
    sink = RecordingSink("rec", N)
    engine = PlaybackEngine(PROFILE, [sink], rate_hz=100, realtime=False, engine_watchdog=None, blend_s=0.05)
    engine.start_stepped()
    m = EnvelopeMapping("l_elbow", gain_deg=300.0, offset_deg=0.0, min_deg=-5.0, max_deg=40.0)
    play_with_sound(engine, wave(), snd, out, clock=host, envelope_mappings=[m])
    heard, angle = [], []
    for _ in range(300):
        host.t += 0.01
        out.pump(host.t)
        engine.tick_once()
        heard.append(out.consumed_frames() / SR)
        angle.append(engine.state.commanded_deg[J])
    heard, angle = np.array(heard), np.array(angle)
    loud = (heard > 0.75) & (heard < 0.95)
    quiet = (heard > 1.75) & (heard < 1.95)
    silent = (heard > 1.3) & (heard < 1.45)
    assert np.all(angle[loud] == pytest.approx(40.0))                 # clipped at the mapping's limit
    assert 5.0 < np.median(angle[quiet]) < 15.0                     # 0.035 RMS x 300
    assert np.all(angle[silent] < 12.0)
    steps = np.abs(np.diff(np.array(sink.writes())[:, J]))
    assert steps.max() <= PROFILE.max_speed_dps[J] / 100 + 1e-9      # the safety layer's velocity limit held
    rise = heard[np.argmax(angle > 5.0)]
    assert 0.5 <= rise < 0.56                                        # on the sound, within attack, a tick and the velocity limit
    engine.shutdown()


def test_live_input_drives_the_joint_through_mirroring_and_other_joints_hold(tmp_path):
    src = FileInput(bursts(tmp_path / "b.wav"), block_frames=160, realtime=True)
    sink = RecordingSink("rec", N)
    engine = PlaybackEngine(PROFILE, [sink], rate_hz=100, realtime=False, arrival_sync=True).start()
    try:
        live = LiveTargets(N)
        m = EnvelopeMapping("l_elbow", gain_deg=300.0, max_deg=40.0)
        env = LiveEnvelope.for_profile(live, PROFILE, m, src.samplerate, on_put=engine.notify_arrival)
        src.add_listener(env.listener)
        engine.mirror(live).result(5)
        src.start()
        src.join(30)
        assert env.puts == src.blocks > 200
        w = np.array(sink.writes())
        assert 35.0 < w[:, J].max() <= 40.0 + 1e-9                  # the loud burst, at the limit (blend: ~)
        others = np.delete(w, J, axis=1)
        assert np.ptp(others[-100:], axis=0).max() < 1e-9            # held where they were
    finally:
        engine.shutdown()
    with pytest.raises(EnvelopeError, match="'jaw' is not a joint of robot 'bioloid'"):
        LiveEnvelope.for_profile(LiveTargets(N), PROFILE, EnvelopeMapping("jaw"), SR)
