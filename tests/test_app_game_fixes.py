"""Game fixes in the control room: the GUI's demo source takes every ``demo://`` option (the
scripted gesture performer for Command mode), high scores shown when a round ends, the Command
table unclipped at the default window size, and event lines stamped with the time of day."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings  # noqa: E402

from app.game_model import GameModel  # noqa: E402
from app.live_feed import LiveFeed, SourceUnavailable, open_source  # noqa: E402
from app.widgets.game_panel import STOP_TEXT, GamePanel  # noqa: E402
from core.game.demo_gestures import GesturePerformer, default_script, teaching_vocabulary  # noqa: E402
from core.robot import load_profile  # noqa: E402

WAIT_MS = 120_000  # generous: both cores may be busy
CLOCK = re.compile(r"^(\d\d):(\d\d):(\d\d)  ")


def _first_frame(frames):
    """The first frame a live iterator yields (``None`` means "nothing yet": skipped)."""
    try:
        return next(f for f in frames if f is not None)
    finally:
        frames.close()


# --- 1. the demo source takes the registry's options ------------------------------------------
GESTURES_10S = "?script=gestures&seconds=10&seed=2"


@pytest.mark.parametrize("argument", ["demo://" + GESTURES_10S, GESTURES_10S])
def test_the_gui_demo_plays_the_scripted_gesture_performer(argument):
    frames, label = open_source("demo", argument)
    first = _first_frame(frames)
    expected = GesturePerformer(default_script(10.0, 2), seed=2).clip()
    assert label == "demo://" + GESTURES_10S
    np.testing.assert_allclose(first.positions, expected.positions[0])


@pytest.mark.parametrize("argument", ["demo://?noise=0.01&lost=0&glitches=0&rate=2&loop=0"])
def test_the_gui_demo_accepts_the_registry_options(argument):
    frames, _ = open_source("demo", argument)
    assert _first_frame(frames).positions.shape == (20, 3)


@pytest.mark.parametrize("argument", ["demo://?script=bogus", "demo://?nope=1", "udp://127.0.0.1:9"])
def test_a_bad_demo_address_is_refused_before_the_feed_switches(argument):
    with pytest.raises(SourceUnavailable):
        open_source("demo", argument)


def test_the_feed_runs_the_gesture_demo():
    feed = LiveFeed(load_profile("bioloid"))
    feed.start("demo", "demo://?script=gestures")
    try:
        deadline = time.monotonic() + WAIT_MS / 1000
        while feed.latest() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert feed.latest() is not None and feed.label == "demo://?script=gestures"
    finally:
        feed.stop()
        feed.join(5.0)


# --- 2..4: the Game panel -----------------------------------------------------------------------
@pytest.fixture
def game(qtbot, tmp_path):
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)   # no source, no engine: the test feeds frames itself
    g = GameModel(model, QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat))
    panel = GamePanel(g)
    qtbot.addWidget(panel)
    yield g, panel
    g.shutdown()
    model.shutdown()


def test_the_high_score_shows_when_the_round_ends(game):
    from core.game.copy_me import motion_reference
    from core.game.modes import LiveCopyScorer
    from core.io.library import Motion
    from tests.test_playback_engine import wave

    g, panel = game
    g.app.library.add(Motion(name="wave", model=wave()))
    g.start_round(["wave"], player="ana")
    g.copy = LiveCopyScorer(motion_reference(g.app.library.get("wave"), g.app.profile), g.app.profile)
    clip = GesturePerformer([("wave", 2.0)], seed=1).clip()
    for i in range(clip.n_frames):
        g.copy.push(clip.frame(i))
    g._finish_copy()
    total = g.high_scores()[0]["total"]
    assert panel.high_scores.text() == f"high scores: 1. ana {total:.0f}"


def test_the_command_table_is_not_clipped_in_the_default_window(qtbot, tmp_path):
    from app.main_window import MainWindow
    from app.model import AppModel
    from core.io.library import Motion

    model = AppModel("bioloid", preview=False)
    win = MainWindow(model, QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat))
    try:
        win.show()
        qtbot.waitExposed(win)
        panel = win.findChildren(GamePanel)[0]
        model.add_motion(Motion(name="demo drumming"))
        model.library.gestures = teaching_vocabulary()   # the demo's five gestures, without training
        panel.refresh_vocabulary()
        win.show_dock("game")
        table = panel.table
        qtbot.waitUntil(lambda: table.isVisible() and table.viewport().width() > 300, timeout=WAIT_MS)
        assert (win.width(), win.height()) == (1600, 1000)
        _assert_unclipped(table)
    finally:
        win.shutdown()
        win.close()


def _assert_unclipped(table) -> None:
    """Every gesture name and response item fits its column, and the columns fill the table."""
    for row in range(table.rowCount()):
        box = table.cellWidget(row, 2)
        items = [box.itemText(i) for i in range(box.count())]
        longest = max(items, key=box.fontMetrics().horizontalAdvance)
        assert STOP_TEXT in items and "demo drumming" in items
        # The text plus the drop-down arrow: the combo's own size hint says how much that takes.
        assert box.fontMetrics().horizontalAdvance(longest) < box.width(), (longest, box.width())
        assert box.sizeHint().width() <= table.columnWidth(2) and box.width() >= box.sizeHint().width()
        item = table.item(row, 0)
        assert table.fontMetrics().horizontalAdvance(item.text()) + 8 <= table.columnWidth(0), item.text()
    used = sum(table.columnWidth(c) for c in range(table.columnCount()))
    assert used >= table.viewport().width() - 2, (used, table.viewport().width())


def _outcome(end: float = 67523.6):
    from core.game.modes import CommandOutcome
    from core.game.spotter import GestureEvent

    return CommandOutcome(GestureEvent("wave", 1.0, end - 1.0, end, end + 0.2), "play", "demo drumming")


def test_an_event_line_gives_the_time_of_day_not_the_source_clock():
    from app.widgets.game_panel import event_line

    now = time.mktime((2026, 12, 24, 14, 3, 27, 0, 0, -1))    # local time
    assert event_line(_outcome(), now) == "14:03:27  wave (100 %) -> played 'demo drumming'"
    assert event_line(_outcome().event, now) == "14:03:27  wave (100 %)"


@pytest.mark.parametrize("spotted", [_outcome(), _outcome(12345.0).event], ids=["command", "off"])
def test_the_events_list_shows_the_time_of_day(game, spotted):
    g, panel = game
    panel.show_event(spotted)
    text = panel.events.item(0).text()
    assert CLOCK.match(text) and "67523" not in text and "12345" not in text, text
