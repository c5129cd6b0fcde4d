"""Shows and sections: an item longer than its motion holds the loop and ends with the outro (real engine)."""

from __future__ import annotations

import threading
import time

import numpy as np

from core.optim.base import fit
from core.playback.engine import PlaybackEngine
from core.playback.state import Mode
from core.robot import load_profile
from core.sound.show_runner import PreparedItem, run_show
from tests.test_playback_sinks import RecordingSink
from tests.test_upg_sections import wave_demo

PROFILE = load_profile("bioloid")


def _watch(engine, stop: threading.Event, seen: list) -> None:
    while not stop.is_set():
        st = engine.state
        seen.append((time.monotonic(), st.motion, st.section, st.holding, st.mode))
        time.sleep(0.02)


def test_an_item_longer_than_its_motion_holds_the_loop_and_ends_with_its_outro():
    motion = fit(wave_demo(seconds=4.0, lower_at=3.0), "fast")
    assert motion.has_loop and motion.section("outro") is not None
    item_s = motion.duration + 3.0
    items = [PreparedItem("wave", motion, None, item_s), PreparedItem("again", motion, None, None)]
    engine = PlaybackEngine(PROFILE, [RecordingSink("rec", len(PROFILE.joints))], rate_hz=100.0,
                            realtime=False).start()
    seen: list = []
    stop = threading.Event()
    watcher = threading.Thread(target=_watch, args=(engine, stop, seen), daemon=True)
    watcher.start()
    try:
        starts = {}
        for i, name in run_show(engine, items, None):
            starts[name] = time.monotonic()
        assert engine.wait_until(lambda s: s.mode == Mode.HOLD or s.estop_latched, 60.0)
        assert not engine.state.estop_latched, engine.state.estop_reason
        # the show's hold request ended with it: the same motion played by hand runs out by itself
        engine.play(motion, loop=False).result(10)
        assert engine.wait_until(lambda s: s.mode == Mode.PLAY, 10.0)
        assert engine.wait_until(lambda s: s.mode == Mode.HOLD or s.estop_latched, 3 * motion.duration + 30.0)
    finally:
        stop.set()
        watcher.join(5)
        engine.shutdown()
    first = [(t, sec, held) for t, m, sec, held, mode in seen if m == "wave" and starts["wave"] <= t < starts["again"]]
    sections = [sec for _, sec, _ in first]
    assert any(held and sec == "loop" for _, sec, held in first)            # the loop was held ...
    assert "outro" in sections and sections.index("outro") > sections.index("loop")   # ... then left for the outro
    # held past the motion's own length (without the hold it would end at motion.duration); how close
    # to item_s it ends is the machine's timing, not asserted here
    assert starts["again"] - starts["wave"] > motion.duration + 1.0, starts["again"] - starts["wave"]
    second = [sec for t, m, sec, held, mode in seen if m == "again" and t >= starts["again"]]
    assert "loop" in second and not any(held for t, m, sec, held, mode in seen if m == "again")


def test_an_item_without_a_loop_or_long_enough_is_not_held():
    motion = fit(wave_demo(seconds=4.0, lower_at=3.0), "fast")
    assert PreparedItem("w", motion, None, None).sustain_until() is None
    assert PreparedItem("w", motion, None, motion.duration - 0.5).sustain_until() is None
    assert PreparedItem("w", motion, None, motion.duration + 2.0).sustain_until() == motion.duration + 2.0
    outro = motion.section("outro")
    assert PreparedItem("w", motion, None, None).outro_s() == np.float64(outro.end - outro.start)
