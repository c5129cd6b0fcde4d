"""The phone head's microphone: a WAV stream over HTTP from a local server, as a live input."""

from __future__ import annotations

import numpy as np
import pytest

from core.playback.targets import LiveTargets
from core.robot import load_profile
from core.sound.envelope import EnvelopeMapping, LiveEnvelope
from core.sound.http_stream import HttpWavInput
from core.sound.soundtrack import SoundError
from tests.sound_http_server import WavStreamServer


def test_the_stream_arrives_whole_in_blocks_and_drives_a_joint():
    sr = 16000
    t = np.arange(2 * sr) / sr
    x = (0.4 * np.sin(2 * np.pi * 440 * t) * (t > 1.0)).astype(np.float32)
    with WavStreamServer(np.stack([x, x], axis=1), sr) as server:
        src = HttpWavInput(server.url, block_frames=160).open()
        assert (src.samplerate, src.channels) == (sr, 2)
        got = []
        src.add_listener(lambda b, t_end: got.append(b))
        profile = load_profile("bioloid")
        live = LiveTargets(len(profile.joints))
        env = LiveEnvelope.for_profile(live, profile, EnvelopeMapping("l_elbow", gain_deg=100.0, max_deg=40.0), sr)
        src.add_listener(env.listener)
        src.start()
        assert src.ended.wait(30) and src.error is None
    y = np.concatenate(got)
    assert len(y) == len(x) and np.allclose(y, x, atol=1e-4)       # channels averaged, every sample
    assert env.puts == src.blocks == 200
    j = list(profile.joint_names).index("l_elbow")
    assert live.latest().targets_deg[j] > 20.0                      # loud at the end of the stream


def test_a_stream_that_is_not_wav_or_not_there_is_named_in_the_error():
    with pytest.raises(SoundError, match="cannot connect"):
        HttpWavInput("http://127.0.0.1:9/none.wav", timeout_s=2).open()
    with WavStreamServer(np.zeros(100, np.float32), 8000) as server:
        with pytest.raises(SoundError, match="cannot connect"):
            HttpWavInput(server.url.replace("audio.wav", "nothing"), timeout_s=5).open()
    with pytest.raises(SoundError, match="not an http"):
        HttpWavInput("rtsp://phone/audio")
