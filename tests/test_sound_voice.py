"""Voice commands on real synthesised speech (espeak-ng into WAV files here), through a real engine."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import soundfile as sf

from core.playback.engine import PlaybackEngine
from core.playback.state import Mode
from core.robot import load_profile
from core.sound.inputs import FileInput
from core.sound.keywords import KeywordError, KeywordSpotter
from core.sound.speech import SpeechError, synthesise
from core.sound.voice import VoiceCommands
from tests.test_playback_engine import wave
from tests.test_playback_sinks import RecordingSink

pytestmark = pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed")
PROFILE = load_profile("bioloid")
N = len(PROFILE.joints)


def utterance(tmp_path, name, text, voice="en-us", speed=160, snr_db=None, seed=0):
    """A WAV file: half a second of silence, the speech, a second of silence; pink-ish noise at snr_db."""
    raw = synthesise(text, tmp_path / f"{name}.raw.wav", voice=voice, speed_wpm=speed)
    x, sr = sf.read(str(raw), dtype="float32")
    x = np.concatenate([np.zeros(sr // 2, np.float32), x, np.zeros(sr, np.float32)])
    if snr_db is not None:
        rng = np.random.default_rng(seed)
        noise = np.cumsum(rng.standard_normal(len(x))).astype(np.float32)
        noise -= np.convolve(noise, np.ones(200) / 200, mode="same")        # brown noise, high-passed
        rms = np.sqrt(np.mean(x[np.abs(x) > 0.01] ** 2))
        x = x + noise / np.sqrt(np.mean(noise ** 2)) * rms / 10 ** (snr_db / 20)
    path = tmp_path / f"{name}.wav"
    sf.write(str(path), x, sr)
    return path


@pytest.fixture
def engine():
    e = PlaybackEngine(PROFILE, [RecordingSink("rec", N)], realtime=False).start()
    yield e
    e.shutdown()


def listen(engine, path, motions=None, busy=None):
    src = FileInput(path, realtime=False)
    vc = VoiceCommands(engine, motions or {}, src.samplerate, thresholds={"dance": 1e-40}, busy=busy)
    src.add_listener(vc.listener)
    src.run()
    assert vc.wait_ack(vc._seq, timeout=120) is not None    # every block recognised
    vc.close()
    assert not vc._process.is_alive()
    return vc.events


@pytest.mark.parametrize("voice,speed,snr", [("en-us", 160, None), ("en-gb+m3", 130, None),
                                             ("en-us+f3", 200, 20.0), ("en-gb-scotland", 160, 15.0)])
def test_stop_in_synthesised_speech_latches_the_emergency_stop(tmp_path, engine, voice, speed, snr):
    engine.play(wave()).result(5)
    path = utterance(tmp_path, "stop", "okay robot stop now", voice, speed, snr)
    events = listen(engine, path)
    assert [e.action for e in events] == ["estop"]
    assert engine.wait_until(lambda s: s.estop_latched, 10)
    assert engine.state.estop_reason == "voice: 'stop'" and engine.state.mode == Mode.ESTOP


def test_a_two_word_stop_phrase_with_its_own_threshold(tmp_path, engine):
    path = utterance(tmp_path, "phrase", "okay robot stop now", "en-us", 160)
    src = FileInput(path, realtime=False)
    # spelled as a user might type it: case and spaces do not matter
    vc = VoiceCommands(engine, {}, src.samplerate, stop_words=("Robot  Stop",), thresholds={"robot stop ": 1e-40})
    src.add_listener(vc.listener)
    src.run()
    assert vc.wait_ack(vc._seq, timeout=120) is not None
    vc.close()
    assert [e.action for e in vc.events] == ["estop"]
    assert engine.wait_until(lambda s: s.estop_latched, 10)
    assert engine.state.estop_reason == "voice: 'robot stop'"


def test_a_threshold_outside_0_1_is_refused_with_the_keyword_named(engine):
    for bad in (0.0, 1.0, 2.5, float("nan"), -1e-20):
        with pytest.raises(KeywordError, match="keyword 'stop': threshold .* must lie between 0 and 1"):
            KeywordSpotter({"stop": bad}, 16000)
    with pytest.raises(KeywordError, match="voice commands: keyword 'robot stop': threshold 3"):
        VoiceCommands(engine, {}, 16000, stop_words=("robot stop",), thresholds={"robot stop": 3})


def test_a_motion_name_starts_it_only_when_armed(tmp_path, engine):
    path = utterance(tmp_path, "dance", "please dance", "en-us", 150)
    engine.emergency_stop("test").result(5)
    events = listen(engine, path, {"dance": wave(name="dance")})
    assert [e.action for e in events] == ["refused"] and "re-arm first" in events[0].why
    assert engine.state.mode == Mode.ESTOP
    engine.rearm().result(10)
    events = listen(engine, path, {"dance": wave(name="dance")})
    assert [e.action for e in events] == ["play"]
    assert engine.wait_until(lambda s: s.mode == Mode.PLAY and s.motion == "dance", 10)


def test_a_motion_name_is_refused_while_a_show_plays_and_the_stop_word_still_acts(tmp_path, engine):
    # Started by voice during a show, a motion cut the show's item and its soundtrack.
    busy = lambda: "a show is playing"                              # noqa: E731
    events = listen(engine, utterance(tmp_path, "dance", "please dance", "en-us", 150),
                    {"dance": wave(name="dance")}, busy=busy)
    assert [(e.action, e.why) for e in events] == [("refused", "a show is playing")]
    assert engine.state.mode != Mode.PLAY
    events = listen(engine, utterance(tmp_path, "stop", "stop", "en-us", 150), {"dance": wave(name="dance")},
                    busy=busy)
    assert events and events[0].action == "estop" and "play" not in [e.action for e in events]


def test_recognition_runs_in_its_own_process_and_a_bad_keyword_fails_there_clearly(engine):
    with pytest.raises(KeywordError, match="voice commands: keyword 'qqxj'"):
        VoiceCommands(engine, {}, 16000, stop_words=("qqxj",))
    vc = VoiceCommands(engine, {}, 16000)
    try:
        assert vc._process.pid != __import__("os").getpid() and vc._process.is_alive()
        seq = vc.listener(np.zeros(320, np.float32), 0.0)
        assert vc.wait_ack(seq, timeout=60)[1] == []
    finally:
        vc.close()


def test_keywords_outside_the_dictionary_and_bad_speech_are_refused_clearly(tmp_path):
    with pytest.raises(KeywordError, match="the word 'zzgrbl' is not in the pronunciation dictionary"):
        KeywordSpotter(["stop", "zzgrbl"], 16000)
    with pytest.raises(SpeechError, match="voice .zz-nonexistent."):
        synthesise("hello", tmp_path / "x.wav", voice="zz-nonexistent")
    with pytest.raises(SpeechError, match="empty text"):
        synthesise("  ", tmp_path / "x.wav")


def test_resampling_to_the_models_rate_is_continuous_across_blocks():
    sp = KeywordSpotter(["stop"], 22050)
    x = np.sin(2 * np.pi * 300 * np.arange(22050) / 22050).astype(np.float32)
    pieces = [sp._resample(x[i:i + 441]) for i in range(0, len(x), 441)]
    y = np.concatenate(pieces)
    t = np.arange(len(y)) / 16000
    assert abs(len(y) - 16000) <= 1
    assert np.max(np.abs(y - np.sin(2 * np.pi * 300 * t))) < 0.01


def test_motion_names_too_short_to_spot_are_not_commands_and_do_not_hide_the_stop_word(tmp_path, engine):
    # With "wa" (2 phones) spotted, "please wave now. stop." fired "wa" three times and missed the stop.
    path = utterance(tmp_path, "wave_stop", "please wave now. stop.", "en-us", 160)
    src = FileInput(path, realtime=False)
    vc = VoiceCommands(engine, {"wa": wave(name="wa"), "wave": wave(name="wave"), "qqxj": None}, src.samplerate)
    try:
        assert set(vc.skipped) == {"wa", "qqxj"} and "too short to spot" in vc.skipped["wa"]
        assert "not in the pronunciation dictionary" in vc.skipped["qqxj"]
        assert set(vc.motions) == {"wave"}
        src.add_listener(vc.listener)
        src.run()
        assert vc.wait_ack(vc._seq, timeout=120) is not None
    finally:
        vc.close()
    assert "wa" not in [e.keyword for e in vc.events]
    assert [e.action for e in vc.events][-1:] == ["estop"] and engine.state.estop_latched
