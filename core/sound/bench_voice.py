"""Voice "stop" on synthesised speech: detection, latency from the end of the word, false alarms.

Corpus (made with espeak-ng each run, nothing stored): ``n`` utterances
carrying "stop" inside a carrier phrase, over voices x speeds x noise levels
in turn; the word is synthesised as its own segment and joined with short
gaps, so where it ends is known to the sample (trailing silence trimmed at
-40 dBFS). Negatives: sentences without the keyword (some with near words:
top, shop, step, stomp, stock) and noise (white, pink, and babble made of
overlapped negative speech), half each, totalling ``negative_minutes``.

Path: the blocks (20 ms, the input's block size) go through
:class:`~core.sound.voice.VoiceCommands` (its recogniser process) with a real
:class:`~core.playback.engine.PlaybackEngine` (thread, null sink): a detection
latches its e-stop, which is re-armed before the next utterance. Latency = the
stream time from the word's end to the end of the block it was detected in,
plus the time from sending that block to its answer arriving back (pipe and
recogniser; blocks are sent one at a time here, which a live input at 1x keeps up with). Misses
and false alarms are counted over every trial.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from core.sound.speech import synthesise

VOICES = ("en-us", "en-gb+m3", "en-us+f3", "en-gb-scotland", "en-029+f2")
SPEEDS = (130, 165, 200)
SNRS_DB = (None, 20.0, 10.0)          # None: clean
CARRIERS = (("okay robot", "now"), ("please", "right there"), ("everybody", "the show"),
            ("", "it"), ("hey puppet", ""))
NEGATIVE_SENTENCES = (
    "the puppet raises its left arm and waves to the children",
    "now turn the head slowly towards the audience",
    "we are at the top of the show and the lights go down",
    "take one step to the side and bow to the audience",
    "the shop around the corner sells wooden toys",
    "stomp your feet and clap your hands together",
    "the stock of batteries is in the blue box",
    "one two three four five six seven eight",
    "tell me a story about a dragon and a knight",
    "the music starts and the dancers take their places",
)
RATE = 22050


def _trim(x: np.ndarray, floor: float = 0.01) -> np.ndarray:
    idx = np.nonzero(np.abs(x) > floor)[0]
    return x[idx[0]:idx[-1] + 1] if len(idx) else x[:0]


def _say(text: str, voice: str, speed: int, tmp: Path) -> np.ndarray:
    import soundfile as sf

    if not text:
        return np.zeros(0, dtype=np.float32)
    path = synthesise(text, tmp / "seg.wav", voice=voice, speed_wpm=speed)
    x, sr = sf.read(str(path), dtype="float32")
    assert sr == RATE, sr
    return _trim(x)


def pink_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """1/f noise by spectral shaping, unit RMS."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n)
    f[0] = f[1]
    x = np.fft.irfft(spec / np.sqrt(f), n)
    return (x / np.sqrt(np.mean(x ** 2))).astype(np.float32)


def add_noise(x: np.ndarray, snr_db: float | None, rng: np.random.Generator) -> np.ndarray:
    if snr_db is None:
        return x
    speech_rms = np.sqrt(np.mean(_trim(x) ** 2))
    noise = pink_noise(len(x), rng) * speech_rms / 10 ** (snr_db / 20)
    return (x + noise).astype(np.float32)


def positive_utterance(i: int, tmp: Path, rng: np.random.Generator, keyword: str = "stop"):
    """(samples, end of the keyword in samples, voice, speed, snr) of utterance ``i``."""
    voice, speed = VOICES[i % len(VOICES)], SPEEDS[(i // len(VOICES)) % len(SPEEDS)]
    snr = SNRS_DB[(i // (len(VOICES) * len(SPEEDS))) % len(SNRS_DB)]
    before, after = CARRIERS[i % len(CARRIERS)]
    gap = np.zeros(int(0.08 * RATE), dtype=np.float32)
    lead = np.zeros(int(0.5 * RATE), dtype=np.float32)
    a, kw, b = (_say(t, voice, speed, tmp) for t in (before, keyword, after))
    parts = [lead, a, gap if len(a) else a, kw]
    end = sum(len(p) for p in parts)
    parts += [gap if len(b) else b, b, np.zeros(int(1.0 * RATE), dtype=np.float32)]
    x = np.concatenate(parts)
    return add_noise(x, snr, rng), end, voice, speed, snr


def negative_audio(minutes: float, tmp: Path, rng: np.random.Generator) -> np.ndarray:
    """Speech without the keyword, then noise (white, pink, babble), ``minutes`` in all."""
    total = int(minutes * 60 * RATE)
    speech: list[np.ndarray] = []
    n = 0
    k = 0
    while n < total // 2:
        s = NEGATIVE_SENTENCES[k % len(NEGATIVE_SENTENCES)]
        x = _say(s, VOICES[k % len(VOICES)], SPEEDS[k % len(SPEEDS)], tmp)
        x = add_noise(np.concatenate([x, np.zeros(int(0.4 * RATE), np.float32)]), SNRS_DB[k % len(SNRS_DB)], rng)
        speech.append(x)
        n += len(x)
        k += 1
    speech_all = np.concatenate(speech)[: total // 2]
    m = (total - len(speech_all)) // 3
    white = 0.05 * rng.standard_normal(m).astype(np.float32)
    pink = 0.05 * pink_noise(m, rng)
    babble = sum(np.roll(speech_all, int(rng.integers(len(speech_all))))[:m] for _ in range(4)) / 2.0
    return np.concatenate([speech_all, white, pink, babble.astype(np.float32)])


class _NullSink:
    name = "null"

    def open(self) -> None: ...
    def close(self) -> None: ...
    def torque_off(self) -> None: ...
    def write(self, targets_deg, t) -> None: ...

    def status(self):
        from core.playback.sink import SinkStatus
        return SinkStatus(True, True, None, [])


def measure_voice(utterances: int = 60, negative_minutes: float = 10.0, seed: int = 0) -> dict:
    from core.playback.engine import PlaybackEngine
    from core.robot import load_profile
    from core.sound.voice import VoiceCommands

    rng = np.random.default_rng(seed)
    engine = PlaybackEngine(load_profile("bioloid"), [_NullSink()], realtime=False).start()
    block = RATE // 50
    detected, latencies, false_alarms = 0, [], 0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            for i in range(utterances):
                x, end, *_ = positive_utterance(i, tmp, rng)
                vc = VoiceCommands(engine, {"wave hello": None}, RATE)
                hit = None
                for j in range(0, len(x), block):
                    sent = time.monotonic()
                    arrived, events = vc.wait_ack(vc.listener(x[j:j + block], sent), 60)
                    if any(e.action == "estop" for e in events):
                        hit = (j + block - end) / RATE + (arrived - sent)
                        break
                vc.close()
                if hit is not None and hit > -0.3:      # a detection well before the word is not this word
                    detected += 1
                    latencies.append(hit)
                    engine.wait_until(lambda s: s.estop_latched, 5.0)
                    engine.rearm().result(10)
            neg = negative_audio(negative_minutes, tmp, rng)
            vc = VoiceCommands(engine, {"wave hello": None}, RATE)
            seq = 0
            for j in range(0, len(neg), block):
                seq = vc.listener(neg[j:j + block], time.monotonic())
                if seq % 200 == 0:
                    vc.wait_ack(seq, 120)         # keep the pipe from filling up
            vc.wait_ack(seq, 120)
            vc.close()
            false_alarms = sum(e.action == "estop" for e in vc.events)
    finally:
        engine.shutdown()
    minutes = len(neg) / RATE / 60
    return {"utterances": utterances, "detected": detected, "detection_pct": 100.0 * detected / utterances,
            "latency_ms_median": float(np.median(latencies) * 1e3) if latencies else float("nan"),
            "latency_ms_max": float(np.max(latencies) * 1e3) if latencies else float("nan"),
            "false_alarms": false_alarms, "negative_minutes": minutes,
            "false_alarms_per_10min": false_alarms / minutes * 10.0, "voices": VOICES, "speeds": SPEEDS,
            "snrs": ["clean" if s is None else s for s in SNRS_DB]}
