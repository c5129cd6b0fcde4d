"""Offline keyword spotting with pocketsphinx (its wheel ships the US English model: nothing to download).

:class:`KeywordSpotter` takes mono float32 blocks at any sample rate,
resamples them to the model's 16 kHz (linear interpolation, continuous across
blocks), feeds pocketsphinx's keyword search and reports each keyword heard.
After a detection the utterance is restarted, so one spoken word gives one
detection.

Thresholds: pocketsphinx scores a keyphrase against a garbage model; the
threshold trades misses for false alarms and depends on the word's length.
:data:`DEFAULT_THRESHOLDS` are one value per syllable count, set once on
speech the benchmark does not use (the CMU documentation's range: 1e-20 for
short words to 1e-40 for long phrases); give ``{"word": threshold}`` to change
one. Words of one or two phones ("bow") are spotted poorly whatever the
threshold: name motions that voice should start with longer words or phrases
("take a bow").
"""

from __future__ import annotations

import numbers
import os
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from core.errors import UPGError

#: Sample rate of pocketsphinx's US English acoustic model.
MODEL_RATE = 16000
#: Fewest phones an optional keyword (a motion's name) needs to be spotted at all: a name of one or two
#: phones ("wa", "bow") fires on many words; heard on "please wave now. stop." the name "wa" fired three
#: times and the stop word, heard without it, was missed.
MIN_OPTIONAL_PHONES = 3
#: Keyphrase threshold by the number of phones in the phrase (fewer phones: a stricter threshold).
DEFAULT_THRESHOLDS = ((3, 1e-15), (5, 1e-20), (8, 1e-25), (11, 1e-30), (10**6, 1e-40))


class KeywordError(UPGError):
    """A keyword is not in the pronunciation dictionary, or the recogniser cannot start."""


@dataclass(frozen=True)
class Detection:
    """A keyword heard: the word, and the input stream time (s) of the block it was heard in."""

    keyword: str
    stream_time: float


class KeywordSpotter:
    """Spot ``keywords`` in a stream of audio blocks.

    Parameters
    ----------
    keywords : iterable of str, or mapping of str to float
        Phrases to spot (lower case words of the dictionary); a mapping gives each its threshold.
    samplerate : int
        Rate of the blocks that will be fed.
    """

    def __init__(self, keywords: Iterable[str] | Mapping[str, float], samplerate: int,
                 optional: Iterable[str] = ()):
        from pocketsphinx import Decoder

        self.samplerate = int(samplerate)
        items = dict(keywords) if isinstance(keywords, Mapping) else {k: None for k in keywords}
        if not items:
            raise KeywordError("no keywords to spot")
        optional = {" ".join(k.lower().split()) for k in optional}
        #: Optional keywords left out, phrase -> why (not in the dictionary, too few phones).
        self.skipped: dict[str, str] = {}
        lookup = Decoder(loglevel="FATAL")
        lines, self.keywords = [], []
        for phrase, threshold in items.items():
            words = phrase.lower().split()
            if not words:
                raise KeywordError(f"empty keyword {phrase!r}")
            phones, unknown = 0, None
            for w in words:
                pron = lookup.lookup_word(w)
                if pron is None:
                    unknown = w
                    break
                phones += len(pron.split())
            text = " ".join(words)
            if text in optional and (unknown is not None or phones < MIN_OPTIONAL_PHONES):
                self.skipped[text] = (f"the word {unknown!r} is not in the pronunciation dictionary"
                                      if unknown is not None else
                                      f"{phones} phone{'s' if phones != 1 else ''}, too short to spot (it would "
                                      f"fire on other words and can hide the stop word; {MIN_OPTIONAL_PHONES} "
                                      "or more are needed)")
                continue
            if unknown is not None:
                raise KeywordError(f"keyword {phrase!r}: the word {unknown!r} is not in the pronunciation "
                                   "dictionary (use words of the English dictionary)")
            if threshold is None:
                threshold = next(t for n, t in DEFAULT_THRESHOLDS if phones <= n)
            elif not (isinstance(threshold, numbers.Real) and 0.0 < float(threshold) < 1.0):
                raise KeywordError(f"keyword {phrase!r}: threshold {threshold!r} must lie between 0 and 1 "
                                   "(smaller spots more and misfires more: 1e-40 to 1e-5 is the usual range)")
            self.keywords.append(text)
            lines.append(f"{text} /{threshold:.0e}/")
        del lookup
        if not lines:
            raise KeywordError("no keywords to spot (every optional one was left out: "
                               + "; ".join(f"{k!r}: {v}" for k, v in self.skipped.items()) + ")")
        fd, self._kws_path = tempfile.mkstemp(prefix="upg-kws-", suffix=".txt")
        with os.fdopen(fd, "w") as fh:
            fh.write("\n".join(lines) + "\n")
        try:
            self._dec = Decoder(kws=self._kws_path, samprate=MODEL_RATE, loglevel="FATAL")
        except Exception as exc:  # noqa: BLE001
            raise KeywordError(f"the keyword recogniser cannot start: {exc}") from None
        finally:
            os.unlink(self._kws_path)
        self._dec.start_utt()
        self._step = self.samplerate / MODEL_RATE
        self._pos = 0.0                       # next output sample, in input samples from the stream start
        self._tail = np.zeros(0, dtype=np.float32)
        self._tail_start = 0                  # input index of self._tail[0]
        self.fed = 0                          # input samples fed so far

    def _resample(self, block: np.ndarray) -> np.ndarray:
        if self.samplerate == MODEL_RATE:
            return block
        x = np.concatenate([self._tail, block])
        end = self._tail_start + len(x) - 1   # last input index available
        n = int(np.floor((end - self._pos) / self._step)) + 1 if end >= self._pos else 0
        idx = self._pos + self._step * np.arange(n) - self._tail_start
        i0 = np.floor(idx).astype(np.int64)
        frac = (idx - i0).astype(np.float32)
        i1 = np.minimum(i0 + 1, len(x) - 1)
        y = x[i0] * (1 - frac) + x[i1] * frac
        self._pos += self._step * n
        keep_from = int(np.floor(self._pos)) - self._tail_start
        keep_from = max(0, min(keep_from, len(x) - 1))
        self._tail = x[keep_from:]
        self._tail_start += keep_from
        return y

    def feed(self, block: np.ndarray) -> list[Detection]:
        """Feed a mono block (float32, -1..1); returns the keywords heard in it (usually none)."""
        block = np.asarray(block, dtype=np.float32).reshape(-1)
        self.fed += len(block)
        y = self._resample(block)
        pcm = (np.clip(y, -1.0, 1.0) * 32767.0).astype(np.int16)
        self._dec.process_raw(pcm.tobytes(), False, False)
        hyp = self._dec.hyp()
        if hyp is None:
            return []
        heard = [w for w in self.keywords if w in hyp.hypstr]
        self._dec.end_utt()           # one word spoken, one detection
        self._dec.start_utt()
        t = self.fed / self.samplerate
        return [Detection(w, t) for w in (heard or [hyp.hypstr.strip()])]

    def close(self) -> None:
        try:
            self._dec.end_utt()
        except Exception:  # noqa: BLE001
            pass
