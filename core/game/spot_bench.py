"""The spotter on the demo's scripted gesture stream: detections, misses, false triggers, latency.

The vocabulary is taught by one demo performer (:func:`teaching_vocabulary`,
3 takes per gesture, seed 100); the spotter then watches another performer
(seed 1: another body, other amplitudes and timings) doing a scripted
sequence of gestures between idle and random arm motion, frame by frame, on
the product's path (:class:`GestureSpotter.push`, the object the game uses).

* detected: an event naming the scripted gesture, emitted between its start
  and 1.5 s after its end; each scripted gesture counts once.
* missed: scripted gestures with no such event.
* false: every other event (wrong name, twice, or during idle/random motion),
  per minute of idle and random motion in the script.
* latency: from the scripted end of the gesture to the moment the event is
  out, i.e. the stream time of the frame that completed it minus the gesture's
  end, plus the measured compute time of that ``push`` call.
* null stream: the scripted stream holds under two minutes of idle and random
  motion, too little to show a rate of 0.2 false triggers a minute; a second
  stream of :data:`NULL_STREAM_S` seconds of idle and random spells only (no
  gesture at all, another seed) counts every event as false. The reported
  ``false_per_min`` is over both streams' idle and random minutes.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from core.game.demo_gestures import FILLERS, GesturePerformer, default_script, teaching_vocabulary
from core.game.spotter import GestureSpotter, train_spotter_recogniser

#: Length of the scripted stream (s) and its seeds (fixed before measuring).
STREAM_S = 180.0
STREAM_SEED = 1
TEACH_SEED = 100
#: How long after a gesture's end an event still counts as its detection (s).
MATCH_WINDOW_S = 1.5
#: Length (s) and seed of the stream of idle and random motion only: with the scripted stream's two
#: minutes, 0 false triggers then bound the rate below 0.2 / min at 95 % (3 / minutes, the rule of three).
NULL_STREAM_S = 900.0
NULL_STREAM_SEED = 2


def filler_script(seconds: float, seed: int) -> list[tuple[str, float]]:
    """Idle and random-motion spells of 2-6 s (random three times in four: the harder case), ``seconds`` in all."""
    rng = np.random.default_rng(seed)
    script: list[tuple[str, float]] = []
    total = 0.0
    while total < seconds:
        d = float(rng.uniform(2.0, 6.0))
        script.append(("random" if rng.random() < 0.75 else "idle", d))
        total += d
    return script


def _run(spotter: GestureSpotter, clip) -> tuple[list[tuple[object, float]], list[float]]:
    """Push every frame of ``clip``: (event, compute time of its push) pairs, and the hop compute times."""
    emitted: list[tuple[object, float]] = []
    steps = []
    for i in range(clip.n_frames):
        c0 = time.perf_counter()
        events = spotter.push(clip.frame(i))
        dt = time.perf_counter() - c0
        if dt > 1e-3:
            steps.append(dt)
        emitted += [(e, dt) for e in events]
    return emitted, steps


def spotting_figures(seconds: float = STREAM_S, seed: int = STREAM_SEED,
                     print_fn: Callable[[str], object] | None = None,
                     null_seconds: float = NULL_STREAM_S) -> dict:
    """Run the spotter over the scripted demo stream.

    Returns
    -------
    dict
        ``detected``, ``missed`` (int), ``false_per_min`` (float), ``latency_ms_median``
        (float or None), plus ``false``, ``idle_minutes``, ``gestures``, ``train_time_s``,
        ``step_ms_median`` (compute time per classification hop) for the report, and
        ``null_false``, ``null_minutes`` (the idle/random-only stream; ``null_seconds`` 0 skips it).
    """
    vocab = teaching_vocabulary(seed=TEACH_SEED)
    t0 = time.perf_counter()
    recogniser, lengths = train_spotter_recogniser(vocab.training_takes(), vocab.symmetric_names())
    train_s = time.perf_counter() - t0
    script = default_script(seconds, seed=seed)
    performer = GesturePerformer(script, seed=seed)
    clip = performer.clip()
    truth = performer.events()
    emitted, steps = _run(GestureSpotter(recogniser, lengths), clip)
    matched: set[int] = set()
    latencies, false = [], 0
    for event, dt in emitted:
        hit = next((k for k, t in enumerate(truth) if k not in matched and t.name == event.name
                    and t.start <= event.emitted_at <= t.end + MATCH_WINDOW_S), None)
        if hit is None:
            false += 1
            continue
        matched.add(hit)
        latencies.append((event.emitted_at - truth[hit].end + dt) * 1e3)
    idle_min = sum(d for kind, d in script if kind in FILLERS) / 60.0
    null_false, null_min = 0, 0.0
    if null_seconds > 0:
        null_script = filler_script(null_seconds, NULL_STREAM_SEED)
        null_events, _ = _run(GestureSpotter(recogniser, lengths),
                              GesturePerformer(null_script, seed=NULL_STREAM_SEED).clip())
        null_false, null_min = len(null_events), sum(d for _, d in null_script) / 60.0
    all_min = idle_min + null_min
    out = {"detected": len(matched), "missed": len(truth) - len(matched),
           "false_per_min": (false + null_false) / all_min if all_min > 0 else 0.0,
           "latency_ms_median": float(np.median(latencies)) if latencies else None,
           "false": false, "idle_minutes": idle_min, "gestures": len(truth), "train_time_s": train_s,
           "step_ms_median": float(np.median(steps) * 1e3) if steps else 0.0,
           "null_false": null_false, "null_minutes": null_min}
    if print_fn is not None:
        lat = "n/a" if out["latency_ms_median"] is None else f"{out['latency_ms_median']:.0f} ms"
        # none seen: at 95 % the rate is below 3 / minutes watched (the rule of three)
        bound = f" (95 % upper bound {3.0 / all_min:.2f}/min)" if false + null_false == 0 and all_min > 0 else ""
        print_fn(f"spotting ({seconds:g} s demo stream, {len(truth)} scripted gestures, {idle_min:.2f} min idle/random; "
                 f"vocabulary of {len(vocab.classes)} gestures x 3 takes trained in {train_s:.2f} s): "
                 f"detected {out['detected']}, missed {out['missed']}, false {false}; "
                 f"idle/random-only stream: {null_false} false in {null_min:.1f} min; "
                 f"false triggers {out['false_per_min']:.2f}/min over {all_min:.1f} min{bound}, latency median {lat}, "
                 f"classification hop median {out['step_ms_median']:.1f} ms")
        missed = [t for k, t in enumerate(truth) if k not in matched]
        if missed:
            print_fn("  missed: " + ", ".join(f"{t.name}@{t.start:.1f}s" for t in missed))
    return out
