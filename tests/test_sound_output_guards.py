"""Guards of the sound paths: the WAV output replaces only its own files (never a library, a recording or a
soundtrack named by mistake), and the phone head's WAV-over-HTTP input refuses a bad header with a message
naming the stream (a local server on 127.0.0.1, bounded)."""

from __future__ import annotations

import argparse
import struct
import subprocess
import sys
import threading
import tracemalloc
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from core.errors import UPGError
from core.sound.http_stream import _MAX_SKIP, HttpWavInput
from core.sound.outputs import WAV_MARK, WavFileOutput, build_output
from core.sound.soundtrack import SoundError, Soundtrack
from tests.sound_support import SimClock, write_tone

REPO = Path(__file__).resolve().parent.parent


# --- the WAV output ------------------------------------------------------------------------------------
def play_through(out: WavFileOutput, sound: Soundtrack, host: SimClock) -> None:
    """One sound started and pumped on a simulated clock until it has been 'heard' whole."""
    out.start(sound)
    for _ in range(10_000):
        if out.done:
            return
        host.t += 0.01
        out.pump(host.t)
    raise AssertionError("the sound never ended")


def run_show(path: Path, sounds: int, tone: Soundtrack) -> WavFileOutput:
    host = SimClock()
    out = WavFileOutput(path, block_frames=256, host_clock=host, paced=False)
    for _ in range(sounds):
        play_through(out, tone, host)
    out.close()
    return out


@pytest.fixture
def tone(tmp_path) -> Soundtrack:
    (tmp_path / "src").mkdir()          # the source apart: the tests count the files beside the output
    return Soundtrack.from_file(write_tone(tmp_path / "src" / "tone.flac", seconds=0.1, samplerate=8000))


def test_a_target_not_named_wav_is_refused_and_the_library_is_untouched(tmp_path):
    lib = tmp_path / "show.upglib"
    lib.write_bytes(b"PK\x03\x04 a library")
    for spec in (f"wav:{lib}", f"wav:{tmp_path / 'new.flac'}"):
        with pytest.raises(SoundError, match=r"must end in \.wav"):
            build_output(spec)
    assert lib.read_bytes() == b"PK\x03\x04 a library" and not (tmp_path / "new.flac").exists()


def test_an_existing_file_that_is_not_a_wav_this_output_wrote_is_refused_naming_it(tmp_path):
    text = tmp_path / "notes.wav"
    text.write_text("not sound")
    theirs = tmp_path / "recording.wav"
    sf.write(str(theirs), np.zeros(80), 8000)                   # a WAV, but not this output's
    folder = tmp_path / "folder.wav"
    folder.mkdir()
    for path, why in ((text, "is not a WAV file"), (theirs, "did not write"), (folder, "is not a file")):
        before = path.read_bytes() if path.is_file() else None
        with pytest.raises(SoundError, match=f"{path}.*{why}"):
            build_output(f"wav:{path}")
        assert before is None or path.read_bytes() == before


def test_a_numbered_sibling_that_is_not_ours_is_refused_before_anything_plays(tmp_path):
    (tmp_path / "o.3.wav").write_text("a note")
    with pytest.raises(SoundError, match=f"{tmp_path / 'o.3.wav'}.*is not a WAV file"):
        build_output(f"wav:{tmp_path / 'o.wav'}")
    assert (tmp_path / "o.3.wav").read_text() == "a note"


def test_a_file_that_appears_after_the_check_is_not_overwritten_either(tmp_path, tone):
    out = build_output(f"wav:{tmp_path / 'o.wav'}")
    (tmp_path / "o.wav").write_text("written meanwhile")
    with pytest.raises(SoundError, match="is not a WAV file"):
        out.start(tone)
    assert (tmp_path / "o.wav").read_text() == "written meanwhile"


def test_a_rerun_replaces_its_own_files_and_removes_an_earlier_runs_extra_items(tmp_path, tone):
    path = tmp_path / "o.wav"
    first = run_show(path, 3, tone)
    assert first.written == [path, tmp_path / "o.2.wav", tmp_path / "o.3.wav"]
    assert sf.SoundFile(str(path)).software.startswith(WAV_MARK)
    user = tmp_path / "o.7.wav"                                 # the user's, beside: never removed
    sf.write(str(user), np.zeros(80), 8000)
    second = run_show(path, 1, tone)                            # (direct use: build_output would refuse o.7)
    assert second.written == [path]
    assert not (tmp_path / "o.2.wav").exists() and not (tmp_path / "o.3.wav").exists()
    assert user.exists() and len(sf.read(str(path))[0]) == 800
    user.unlink()
    assert isinstance(build_output(f"wav:{path}"), WavFileOutput)   # its own file: accepted


def test_the_cli_refuses_wav_of_the_library_with_exit_2_and_nothing_played(tmp_path):
    from core.io.library import Library, Motion
    from tests.test_playback_engine import wave

    lib_path = tmp_path / "s.upglib"
    lib = Library(path=lib_path)
    lib.add(Motion.from_model("wave", wave()))
    lib.save()
    before = lib_path.read_bytes()
    r = subprocess.run([sys.executable, "-m", "core", "show", f"{lib_path}::wave", "--sink", "mujoco",
                        "--audio", f"wav:{lib_path}", "--no-realtime"], cwd=REPO, capture_output=True,
                       text=True, timeout=240)
    assert r.returncode == 2 and str(lib_path) in r.stderr and ".wav" in r.stderr, r.stderr
    assert lib_path.read_bytes() == before and "show 'wave'" not in r.stdout


# --- the WAV-over-HTTP input ---------------------------------------------------------------------------
class RawServer:
    """Serves ``body`` (bytes) after the HTTP headers, then holds the connection up to ``hold_s`` (bounded)."""

    def __init__(self, body: bytes, hold_s: float = 0.0, repeat: tuple[bytes, int] | None = None):
        release = self.release = threading.Event()

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a):  # quiet
                pass

            def do_GET(self):
                self.send_response(200)
                self.send_header("Content-Type", "audio/wav")
                self.end_headers()
                try:
                    self.wfile.write(body)
                    for _ in range(repeat[1] if repeat else 0):
                        if release.is_set():
                            break
                        self.wfile.write(repeat[0])
                    self.wfile.flush()
                    release.wait(hold_s)
                except (BrokenPipeError, ConnectionResetError):    # the client gave up: expected
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/audio.wav"
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> "RawServer":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.release.set()
        self.httpd.shutdown()
        self.httpd.server_close()


RIFF = b"RIFF" + struct.pack("<I", 0xFFFFFFFF) + b"WAVE"
DATA = b"data" + struct.pack("<I", 0xFFFFFFFF)


def fmt_chunk(rate: int = 16000, channels: int = 1, bits: int = 16) -> bytes:
    return b"fmt " + struct.pack("<I", 16) + struct.pack("<HHIIHH", 1, channels, rate, rate * 2 * channels,
                                                          2 * channels, bits)


def refused(body: bytes, match: str, **server) -> SoundError:
    with RawServer(body, **server) as srv:
        with pytest.raises(SoundError, match=match) as err:
            HttpWavInput(srv.url, timeout_s=2.0).open()
        assert srv.url in str(err.value)
    return err.value


def test_a_short_or_cut_fmt_chunk_is_a_sound_error_naming_the_stream():
    refused(RIFF + b"fmt " + struct.pack("<I", 2) + b"\x01\x00" + DATA, "'fmt ' chunk has 2 bytes, 16 at least")
    refused(RIFF + b"fmt " + struct.pack("<I", 16) + b"\x01\x00\x01\x00", "header ends in its 'fmt ' chunk")


def test_a_zero_rate_or_no_channels_is_said_as_such_not_as_a_format():
    refused(RIFF + fmt_chunk(rate=0) + DATA, "sample rate is 0 Hz")
    refused(RIFF + fmt_chunk(channels=0) + DATA, "0 channels")
    refused(RIFF + fmt_chunk(bits=24) + DATA, "format 1, 24 bits; 16-bit PCM")


def test_a_huge_fmt_chunk_is_refused_by_the_skip_limit_without_buffering_it():
    huge = RIFF + b"fmt " + struct.pack("<I", 0xFFFFFFF0)
    tracemalloc.start()
    try:
        refused(huge, f"more than {_MAX_SKIP} bytes of header chunks", repeat=(bytes(1 << 16), 160))  # 10 MB sent
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 * _MAX_SKIP


def test_a_long_skipped_chunk_is_refused_and_a_short_one_is_skipped():
    refused(RIFF + b"LIST" + struct.pack("<I", 2 * _MAX_SKIP), "more than", repeat=(bytes(1 << 16), 40))
    ok = RIFF + b"junk" + struct.pack("<I", 5000) + bytes(5000) + fmt_chunk(rate=40) + DATA + bytes(400)
    with RawServer(ok) as srv:
        src = HttpWavInput(srv.url, timeout_s=2.0).open()
        assert (src.samplerate, src.channels, src.block_frames) == (40, 1, 1)   # a block of 0 would never advance
        src._resp.close()


def test_a_stream_stalled_in_its_header_names_the_url_and_the_timeout():
    with RawServer(RIFF, hold_s=10.0) as srv:
        with pytest.raises(SoundError, match=r"no data for 0\.5 s while reading the WAV header") as err:
            HttpWavInput(srv.url, timeout_s=0.5).open()
        assert srv.url in str(err.value)


def test_a_header_problem_ends_the_cli_with_exit_2_and_the_message(capsys):
    from core.cli import _run

    assert issubclass(SoundError, UPGError)
    with RawServer(RIFF + b"fmt " + struct.pack("<I", 2) + b"\x01\x00" + DATA) as srv:
        code = _run(argparse.Namespace(func=lambda a: HttpWavInput(srv.url, timeout_s=2.0).open() and 0),
                    stop_signals=False)
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(f"error: {srv.url}: the WAV 'fmt ' chunk") and "Traceback" not in err
