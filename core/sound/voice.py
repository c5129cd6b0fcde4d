"""Voice commands: keywords heard on a live input become engine commands.

``"stop"`` (configurable) latches the emergency stop: an *extra* path beside
the keyboard, the e-stop bar and ``python -m core estop``, never instead of
them (speech recognition can miss a word; it must never be the only way).
A motion's name starts that motion, only while the engine is armed (no e-stop
latched): a voice can never re-arm or move a stopped robot.

The recogniser runs in a **process of its own** (:mod:`multiprocessing`,
spawned): pocketsphinx holds the interpreter lock while it decodes (calls of
2-60 ms), which in the engine's process made a 5 ms sleeper wake up to 57 ms
late; in a child process it costs the engine nothing. The input's thread only
sends blocks down a pipe; a light thread here reads the detections back and
sends the engine commands.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.sound.keywords import KeywordSpotter

#: The default emergency-stop word.
STOP_WORD = "stop"


@dataclass(frozen=True)
class VoiceEvent:
    """What a heard keyword did: ``action`` is ``estop``, ``play`` or ``refused`` (with ``why``)."""

    keyword: str
    action: str
    host_time: float
    why: str = ""


class VoiceCommands:
    """Listen to ``audio_input`` and command ``engine``.

    Parameters
    ----------
    engine : PlaybackEngine
    motions : mapping of str to object
        Spoken name -> what ``engine.play`` (or ``play``) is given.
    samplerate : int
        Rate of the input's blocks.
    stop_words : tuple of str
        Words that latch the e-stop.
    play : callable ``(name, motion) -> Future``, optional
        How a motion is started (default ``engine.play(motion, name=name)``; a show passes its soundtrack player).
    on_event : callable ``(VoiceEvent) -> None``, optional
        Told of every keyword heard (log, GUI).
    busy : callable ``() -> str or None``, optional
        Why a motion name may not start its motion now (None: it may); the stop word always acts.
        A show passes one: a motion started by voice cut the show's item and its soundtrack.
    """

    def __init__(self, engine: Any, motions: Mapping[str, Any], samplerate: int,
                 stop_words: tuple[str, ...] = (STOP_WORD,), play: Callable[[str, Any], Any] | None = None,
                 on_event: Callable[[VoiceEvent], None] | None = None,
                 thresholds: Mapping[str, float] | None = None, busy: Callable[[], str | None] | None = None):
        self.engine = engine
        self._busy = busy or (lambda: None)
        # Phrases are compared with what the spotter reports: lower case, words joined by one space.
        self.motions = {_phrase(k): v for k, v in motions.items()}
        self.stop_words = tuple(_phrase(w) for w in stop_words)
        clash = set(self.stop_words) & set(self.motions)
        if clash:
            raise ValueError(f"{sorted(clash)[0]!r} is both a stop word and a motion name")
        given = {_phrase(k): v for k, v in (thresholds or {}).items()}
        words = {w: given.get(w) for w in (*self.stop_words, *self.motions)}
        self._play = play or (lambda name, motion: engine.play(motion, name=name))
        self._on_event = on_event
        self.events: list[VoiceEvent] = []
        ctx = mp.get_context("spawn")
        self._to_child, child_in = ctx.Pipe(duplex=False)[::-1]
        child_out, self._from_child = ctx.Pipe(duplex=False)[::-1]
        self._send_lock = threading.Lock()
        self._process = ctx.Process(target=_recogniser, args=(child_in, child_out, words, int(samplerate),
                                                              tuple(self.motions)),
                                    name="upg-voice-recogniser", daemon=True)
        self._process.start()
        child_in.close()
        child_out.close()
        ready = self._from_child.recv() if self._from_child.poll(60) else ("error", "did not start in 60 s")
        if ready[0] != "ready":
            self._process.kill()
            from core.sound.keywords import KeywordError
            raise KeywordError(f"voice commands: {ready[1]}")
        #: Motion names that are not voice commands, name -> why (too short to spot, not in the dictionary).
        self.skipped: dict[str, str] = dict(ready[1])
        for name in self.skipped:
            self.motions.pop(name, None)
        self._acks: dict[int, tuple[float, list[str]]] = {}
        self._ack_cond = threading.Condition()
        self._seq = 0
        self._closed = False
        self._thread = threading.Thread(target=self._read, name="voice-commands", daemon=True)
        self._thread.start()

    def listener(self, block: np.ndarray, t_end: float) -> int:
        """The input's callback (any thread): send the block to the recogniser; returns its sequence number."""
        with self._send_lock:
            if self._closed:
                return -1
            self._seq += 1
            seq = self._seq
            try:
                self._to_child.send((seq, np.ascontiguousarray(block, dtype=np.float32)))
            except (OSError, ValueError):      # the recogniser is gone: the other stop paths remain
                return -1
        return seq

    def wait_ack(self, seq: int, timeout: float = 30.0) -> tuple[float, list[VoiceEvent]] | None:
        """Wait until block ``seq`` was recognised: (host time its answer arrived, what it did)."""
        with self._ack_cond:
            if not self._ack_cond.wait_for(lambda: seq in self._acks or self._closed, timeout):
                return None
            return self._acks.pop(seq, None)

    def _read(self) -> None:
        while True:
            try:
                seq, words = self._from_child.recv()
            except (EOFError, OSError):
                break
            now = time.monotonic()
            events = []
            for word in words:
                try:
                    events.append(self._act(word))
                except Exception as exc:  # noqa: BLE001 - the voice path failing must not take anything down
                    events.append(self._record(VoiceEvent(word, "refused", now, f"error: {exc}")))
            with self._ack_cond:
                self._acks[seq] = (now, events)
                if len(self._acks) > 1000:              # nobody waits on these: keep the newest
                    for k in sorted(self._acks)[:500]:
                        self._acks.pop(k, None)
                self._ack_cond.notify_all()
        with self._ack_cond:
            self._closed = True
            self._ack_cond.notify_all()

    def _act(self, keyword: str) -> VoiceEvent:
        now = time.monotonic()
        if keyword in self.stop_words:
            self.engine.emergency_stop(f"voice: {keyword!r}")
            return self._record(VoiceEvent(keyword, "estop", now))
        motion = self.motions.get(keyword)
        if motion is None:
            return self._record(VoiceEvent(keyword, "refused", now, "not a command"))
        if self.engine.state.estop_latched:
            return self._record(VoiceEvent(keyword, "refused", now, "emergency stop latched: re-arm first "
                                           "(a voice command never re-arms)"))
        busy = self._busy()
        if busy:
            return self._record(VoiceEvent(keyword, "refused", now, busy))
        self._play(keyword, motion)
        return self._record(VoiceEvent(keyword, "play", now))

    def _record(self, event: VoiceEvent) -> VoiceEvent:
        self.events.append(event)
        if self._on_event is not None:
            try:
                self._on_event(event)
            except Exception:  # noqa: BLE001
                pass
        return event

    def close(self) -> None:
        """Stop the recogniser process (waits at most a few seconds)."""
        with self._send_lock:
            if not self._closed:
                try:
                    self._to_child.send(None)
                except (OSError, ValueError):
                    pass
            self._closed = True
        self._process.join(5.0)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(2.0)
        self._thread.join(2.0)
        self._to_child.close()
        self._from_child.close()


def _phrase(text: str) -> str:
    return " ".join(text.lower().split())


def _recogniser(conn_in, conn_out, words: dict, samplerate: int, optional: tuple = ()) -> None:
    """The child process: blocks in, (seq, keywords heard) out, one answer per block.

    ``optional`` (the motion names) may be left out by the spotter; its first answer lists them.
    """
    try:
        from core.sound.keywords import KeywordSpotter

        spotter = KeywordSpotter(words if any(v is not None for v in words.values()) else list(words), samplerate,
                                 optional=optional)
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises it
        conn_out.send(("error", str(exc)))
        return
    conn_out.send(("ready", sorted(spotter.skipped.items())))
    while True:
        try:
            item = conn_in.recv()
        except (EOFError, OSError):
            return
        if item is None:
            return
        seq, block = item
        conn_out.send((seq, [d.keyword for d in spotter.feed(block)]))
