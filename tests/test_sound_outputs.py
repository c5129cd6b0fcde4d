"""Output selection and the PortAudio callback's work (no sound card here: the callback is driven by hand)."""

from __future__ import annotations

import queue
import threading

import numpy as np
import pytest

from core.sound.clock import AudioClock
from core.sound.outputs import WavFileOutput, build_output, list_devices
from core.sound.portaudio import PortAudioOutput, resolve_device
from core.sound.soundtrack import SoundError


def test_output_specs_are_parsed_or_refused_clearly(tmp_path):
    assert isinstance(build_output(f"wav:{tmp_path / 'a.wav'}"), WavFileOutput)
    assert build_output("none") is None
    assert isinstance(build_output("portaudio:2"), PortAudioOutput)
    with pytest.raises(SoundError, match="expected wav:FILE, portaudio"):
        build_output("speaker")
    with pytest.raises(SoundError, match="'wav' needs a file"):
        build_output("wav:")


def test_without_a_sound_card_portaudio_says_what_to_use_instead():
    if list_devices():
        pytest.skip("this machine has a sound output device")
    with pytest.raises(SoundError, match="no sound output device found .*use --audio wav:FILE"):
        resolve_device(None)


def test_the_callback_copies_blocks_anchors_the_clock_and_waits_on_an_underrun():
    out = PortAudioOutput()
    out.clock = AudioClock(8000, 4)
    out._queue = queue.Queue()
    out._pending = np.zeros((0, 1), dtype=np.float32)
    out._frames_out = 0
    out._exhausted = False
    out._stop = threading.Event()
    for i in range(3):
        out._queue.put(np.full((3, 1), i + 1, dtype=np.float32))
    buf = np.empty((4, 1), dtype=np.float32)
    assert out.fill(buf, heard_at=10.0)
    assert buf[:, 0].tolist() == [1, 1, 1, 2] and out.clock.position(10.0) == 0.0
    assert out.fill(buf, heard_at=10.0005)
    assert buf[:, 0].tolist() == [2, 2, 3, 3]
    assert out.clock.position(10.0005) == pytest.approx(4 / 8000)
    assert out.fill(buf, heard_at=10.001)            # underrun: silence, the sound does not advance
    assert buf[:, 0].tolist() == [3, 0, 0, 0] and out.underruns == 1
    out._exhausted = True
    assert not out.fill(buf, heard_at=10.0015)       # over: the stream stops
    assert out._frames_out == 9


def test_the_audio_clock_never_goes_back_and_stops_after_a_stalled_output():
    clock = AudioClock(1000, 10)                     # 10 ms blocks
    assert clock.position(5.0) is None
    clock.anchor(100, 5.0)
    assert clock.position(5.005) == pytest.approx(0.105)
    clock.anchor(100, 5.01)                          # a late anchor: the reading holds, never goes back
    assert clock.position(5.006) == pytest.approx(0.105)
    assert clock.position(5.5) == pytest.approx(0.1 + 0.02)   # no anchor for long: at most 2 blocks ahead
