"""The Game panel (pytest-qt): live class scores, the spotted gesture in big type, the Command table,
Teach gesture, and a Copy-me score."""

from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings  # noqa: E402

from app.game_model import GameModel  # noqa: E402
from app.widgets.game_panel import BIG_PT, STOP_TEXT, GamePanel  # noqa: E402
from core.game.demo_gestures import GesturePerformer  # noqa: E402
from core.game.vocabulary import STOP_RESPONSE  # noqa: E402

WAIT_MS = 120_000  # generous: both cores may be busy


@pytest.fixture
def game(qtbot, tmp_path):
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)   # no source, no engine: the test feeds frames itself
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat)
    g = GameModel(model, settings)
    panel = GamePanel(g)
    qtbot.addWidget(panel)
    yield g, panel
    g.shutdown()
    model.shutdown()


def test_demo_vocabulary_fills_the_command_table_and_bindings_reach_the_library(game, qtbot):
    g, panel = game
    with qtbot.waitSignal(g.trainingChanged, timeout=WAIT_MS, check_params_cb=lambda s: s == "ready"):
        panel.demo_button.click()
    assert panel.table.rowCount() == 5
    assert panel.table.item(0, 0).text().startswith("wave")
    box = panel.table.cellWidget(1, 2)                      # "raise"
    box.setCurrentText(STOP_TEXT)
    assert g.vocabulary.get("raise").response == STOP_RESPONSE and g.app.library.dirty
    assert set(panel.bars) == {"wave", "raise", "flap", "punch", "halt", "_null"}


def test_each_pick_binds_its_own_rows_gesture_and_no_drop_down_is_left_over(game, qtbot):
    # Each change rebuilt every drop-down (twice) from inside the picked one's signal: the old ones
    # stayed drawn over the table, and a pick in row 1 bound the last row's gesture.
    from PySide6.QtWidgets import QComboBox

    g, panel = game
    from core.io.library import Motion

    g.app.add_motion(Motion(name="demo drumming"))
    with qtbot.waitSignal(g.trainingChanged, timeout=WAIT_MS, check_params_cb=lambda s: s == "ready"):
        panel.demo_button.click()
    names = [c.name for c in g.vocabulary.classes]
    for row in (0, 3, 0, 2):
        panel.table.cellWidget(row, 2).setCurrentText("demo drumming")
        assert g.vocabulary.get(names[row]).response == "demo drumming"
        panel.table.cellWidget(row, 2).setCurrentText(STOP_TEXT)
        assert g.vocabulary.get(names[row]).response == STOP_RESPONSE
        boxes = panel.table.viewport().findChildren(QComboBox)
        assert len(boxes) == panel.table.rowCount() == len(names)
    untouched = [n for k, n in enumerate(names) if k not in (0, 2, 3)]
    assert all(g.vocabulary.get(n).response is None for n in untouched)


def test_a_performed_gesture_shows_in_big_type_with_live_scores(game, qtbot):
    g, panel = game
    with qtbot.waitSignal(g.trainingChanged, timeout=WAIT_MS, check_params_cb=lambda s: s == "ready"):
        g.teach_demo_vocabulary()
    clip = GesturePerformer([("idle", 2.0), ("flap", 2.0), ("idle", 2.0)], seed=4).clip()
    for i in range(clip.n_frames):
        g.push_frame(clip.frame(i))                          # what the game thread does with each feed frame
    qtbot.waitUntil(lambda: panel.last_gesture.text().startswith("flap"), timeout=WAIT_MS)
    assert panel.last_gesture.font().pointSize() == BIG_PT
    assert panel.events.count() == 1
    assert max(bar.value() for bar in panel.bars.values()) > 0


def test_teach_gesture_records_takes_and_too_short_ones_are_dropped(game, qtbot):
    g, panel = game
    panel.teach_name.setText("bow")
    panel.teach_button.setChecked(True)
    clip = GesturePerformer([("punch", 1.2)], seed=2).clip()
    for i in range(clip.n_frames):
        g.push_frame(clip.frame(i))
    panel.teach_button.setChecked(False)
    assert [len(c.takes) for c in g.vocabulary.classes] == [1] and g.vocabulary.names() == ["bow"]
    assert panel.table.rowCount() == 1 and panel.table.item(0, 1).text() == "1"
    panel.teach_button.setChecked(True)
    g.push_frame(clip.frame(0))
    panel.teach_button.setChecked(False)
    assert panel.status.text() == "take too short: not kept" and len(g.vocabulary.get("bow").takes) == 1


def test_copy_score_is_shown_big_with_its_breakdown(game):
    from core.capture.pipeline import clip_to_robot
    from core.game.copy_me import score_take

    g, panel = game
    ref = clip_to_robot(GesturePerformer([("wave", 2.0)], seed=1).clip(), g.app.profile)
    panel.show_copy_score(score_take(ref, ref))
    assert panel.score.text() == "100 / 100" and "r_elbow 100" in panel.breakdown.text()


def test_the_high_score_table_kept_in_the_settings_is_shown(qtbot, tmp_path):
    import json

    from app.model import AppModel

    settings = QSettings(str(tmp_path / "hs.ini"), QSettings.IniFormat)
    settings.setValue("game/high_scores", json.dumps([{"player": "ana", "total": 271.0, "motions": 3,
                                                        "date": "2026-12-16T10:00:00+00:00"}]))
    model = AppModel("bioloid", preview=False)
    g = GameModel(model, settings)
    try:
        panel = GamePanel(g)
        qtbot.addWidget(panel)
        assert panel.high_scores.text() == "high scores: 1. ana 271"
    finally:
        g.shutdown()
        model.shutdown()


def _one_motion(g) -> None:
    from core.io.library import Motion
    from tests.test_playback_engine import wave

    g.app.library.add(Motion(name="wave", model=wave()))


def test_copy_from_the_mode_box_starts_a_round_and_the_stop_ends_it_unscored(game):
    # The box used to show "copy" while nothing started, and a stop during the robot's
    # demonstration went on to score the round and keep it in the high scores.
    g, panel = game
    _one_motion(g)
    panel.mode_box.setCurrentText("copy")
    assert g.mode == "copy" and g.round is not None and g.round.motions == ["wave"]
    g.app.emergency_stop("test")
    assert g.mode == "off" and g.round is None and g.copy is None
    assert panel.mode_box.currentText() == "off" and "not scored" in panel.status.text()
    g._finish_copy()                      # a deadline that comes after the stop scores nothing
    assert g.high_scores() == []
    panel.mode_box.setCurrentText("copy")  # refused while latched: the box shows the mode in force
    assert g.mode == "off" and g.round is None and panel.mode_box.currentText() == "off"
    assert any("latched" in e.message for e in g.app.errors.entries)


def test_a_finished_round_is_kept_and_the_mode_goes_back_to_off(game):
    from core.game.copy_me import motion_reference
    from core.game.modes import LiveCopyScorer

    g, panel = game
    _one_motion(g)
    g.start_round(["wave"])
    g.copy = LiveCopyScorer(motion_reference(g.app.library.get("wave"), g.app.profile), g.app.profile)
    clip = GesturePerformer([("wave", 2.0)], seed=1).clip()
    for i in range(clip.n_frames):
        g.copy.push(clip.frame(i))
    g._finish_copy()
    assert g.round.done and g.mode == "off" and panel.mode_box.currentText() == "off"
    assert len(g.high_scores()) == 1
