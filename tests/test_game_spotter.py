"""Live spotting on the demo's scripted gesture stream (no sensor): events in order, none while idle."""

from __future__ import annotations

import pytest

from core.game.demo_gestures import GesturePerformer, teaching_vocabulary
from core.game.recogniser import GestureRecogniser
from core.game.spotter import GestureSpotter, spot_clip, train_spotter_recogniser


@pytest.fixture(scope="module")
def spotter_parts():
    vocab = teaching_vocabulary(seed=100)
    return train_spotter_recogniser(vocab.training_takes(), vocab.symmetric_names())


def test_spotter_reports_each_scripted_gesture_once_after_it_ends(spotter_parts):
    recogniser, lengths = spotter_parts
    script = [("idle", 2.0), ("wave", 2.0), ("idle", 2.5), ("raise", 1.8), ("random", 3.5), ("flap", 2.0),
              ("idle", 2.0)]
    performer = GesturePerformer(script, seed=5)      # another body and timing than the teacher's
    events = spot_clip(GestureSpotter(recogniser, lengths), performer.clip())
    truth = performer.events()
    assert [e.name for e in events] == [t.name for t in truth]
    for e, t in zip(events, truth):
        assert t.start < e.emitted_at <= t.end + 1.0     # after the gesture (within a second), never before it began
        assert 0.0 <= e.confidence <= 1.0 and e.start < e.end <= e.emitted_at


def test_a_held_gesture_is_spotted_not_swallowed_by_the_null_class(spotter_parts):
    # halt (raise, hold, lower): half of it carries most of its shape, so while the null class held gesture
    # halves it took nearly every halt (1 of these 9 spotted); onsets and endings alone do not
    recogniser, lengths = spotter_parts
    script = [("idle", 2.0), ("halt", 1.5), ("idle", 2.5), ("punch", 1.2), ("idle", 2.0), ("halt", 1.4),
              ("random", 3.0), ("halt", 1.6), ("idle", 2.0)]
    spotted = 0
    for seed in (5, 7, 8):
        performer = GesturePerformer(script, seed=seed)
        truth = performer.events()
        for e in spot_clip(GestureSpotter(recogniser, lengths), performer.clip()):
            during = [t for t in truth if t.start < e.emitted_at <= t.end + 1.0]
            assert during, f"event {e.name} at {e.emitted_at:.1f} s outside every gesture"
            spotted += e.name == "halt" and during[0].name == "halt"
    assert spotted >= 5, spotted


def test_onsets_and_endings_are_null_examples_at_a_low_frame_rate_too():
    from core.game.spotter import MIN_FRAMES, PARTIAL_FRACTION, null_windows

    clip = GesturePerformer([("halt", 1.5)], seed=3, fps=15.0).clip()    # 22 frames: a fifth is 4
    assert int(round(PARTIAL_FRACTION * clip.n_frames)) < MIN_FRAMES
    onset, ending = null_windows([("halt", clip)], (1.5,))
    assert onset.n_frames == ending.n_frames == MIN_FRAMES
    assert onset.times[0] == clip.times[0] and ending.times[-1] == clip.times[-1]


def test_spotter_stays_silent_while_the_player_is_idle_or_moving_at_random(spotter_parts):
    recogniser, lengths = spotter_parts
    performer = GesturePerformer([("idle", 3.0), ("random", 5.0), ("idle", 2.0), ("random", 5.0)], seed=6)
    spotter = GestureSpotter(recogniser, lengths)
    assert spot_clip(spotter, performer.clip()) == []
    assert set(spotter.scores) == set(recogniser.classes)  # the live class scores a display shows


def test_spotter_needs_a_null_class():
    vocab = teaching_vocabulary(seed=100)
    vocab.null_takes.clear()
    with pytest.raises(ValueError, match="null class"):
        GestureSpotter(GestureRecogniser().fit(vocab.training_takes()), (1.0,))


def test_the_null_stream_script_holds_idle_and_random_motion_only():
    from core.game.demo_gestures import FILLERS
    from core.game.spot_bench import filler_script

    script = filler_script(120.0, seed=2)
    assert {kind for kind, _ in script} <= set(FILLERS) and {kind for kind, _ in script} == set(FILLERS)
    assert sum(d for _, d in script) >= 120.0 and all(2.0 <= d <= 6.0 for _, d in script)
    assert filler_script(120.0, seed=2) == script          # seeded: the benchmark's stream is fixed
