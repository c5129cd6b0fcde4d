"""GUI fixes from the audit: the Hold toggle follows the engine, Transport's Train is disabled while
training, a show refused while the stop is latched says so, the soundtrack dialog opens in the
library's folder, a bad form field in a comparison is a message, and nothing is clipped at the
default 1600x1000 (Transport, Optimiser, comparison table, timeline header, skeleton file field)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QPoint, Qt  # noqa: E402
from PySide6.QtGui import QTextDocument  # noqa: E402

from app.model import AppModel  # noqa: E402
from core.io.library import Motion  # noqa: E402
from tests.test_app_layout import window  # noqa: E402,F401  (the default-size window fixture)

WAIT_MS = 30000


@pytest.fixture
def app_model():
    model = AppModel("bioloid", preview=False)
    yield model
    model.host.engine = None
    model.shutdown()




def _engine(**state):
    """A stand-in engine: only its state is read by the widgets under test."""
    base = dict(mode="play", section="loop", holding=False, estop_latched=False, motion="wave")
    return SimpleNamespace(state=SimpleNamespace(**{**base, **state}))


# --- 1, 2: Transport ------------------------------------------------------------------------
def test_hold_toggle_follows_the_engine_without_sending_a_command(qtbot, app_model, monkeypatch):
    from app.widgets.transport import TransportBar

    calls = []
    monkeypatch.setattr(app_model.engine_control, "hold_loop", lambda on: calls.append(on) or True)
    bar = TransportBar(app_model, lambda: None)
    qtbot.addWidget(bar)
    bar.show()
    app_model.host.engine = _engine(holding=True)          # a Loop play holds its loop
    bar.refresh(0)
    assert bar.hold_button.isChecked() and "(held)" in bar.section_label.text()
    app_model.host.engine.state.holding = False             # Finish, a show's item, another play
    bar.refresh(0)
    assert not bar.hold_button.isChecked()
    assert calls == []                                       # set from the engine: no command
    qtbot.mouseClick(bar.hold_button, Qt.LeftButton)        # a click is not undone before the engine has it
    bar.refresh(0)
    assert calls == [True] and bar.hold_button.isChecked()


def test_transport_train_is_disabled_while_training(qtbot, app_model):
    from app.widgets.transport import TransportBar

    bar = TransportBar(app_model, lambda: None)
    qtbot.addWidget(bar)
    app_model.trainingStarted.emit("fast")
    assert not bar.train_button.isEnabled()
    app_model.trainingEnded.emit()
    assert bar.train_button.isEnabled()


# --- 3: Show ----------------------------------------------------------------------------------
def test_a_show_is_refused_while_the_stop_is_latched_and_says_why(qtbot, app_model):
    from app.show_model import ShowModel
    from app.widgets.show_panel import ShowPanel
    from tests.test_playback_engine import wave

    app_model.library.add(Motion.from_model("wave", wave()))
    shows = ShowModel(app_model)
    panel = ShowPanel(shows)
    qtbot.addWidget(panel)
    errors = []
    app_model.errorRaised.connect(lambda m, d: errors.append(m))
    app_model.host.engine = _engine(mode="estop", estop_latched=True)
    panel.picker.setCurrentText("wave")
    qtbot.mouseClick(panel.play_button, Qt.LeftButton)
    assert shows.playing is None and shows._worker is None
    assert errors and "emergency stop is latched (re-arm first)" in errors[-1]
    assert "not played" in panel.status.text()


def test_the_soundtrack_dialog_opens_in_the_librarys_folder_else_home(qtbot, app_model, tmp_path, monkeypatch):
    from PySide6.QtWidgets import QFileDialog

    from app.show_model import ShowModel
    from app.widgets.show_panel import ShowPanel

    app_model.library.add(Motion(name="wave"))
    panel = ShowPanel(ShowModel(app_model))
    qtbot.addWidget(panel)
    opened = []
    def dialog(parent, title, folder, filters):
        opened.append(folder)
        return "", ""

    monkeypatch.setattr(QFileDialog, "getOpenFileName", staticmethod(dialog))
    panel.picker.setCurrentText("wave")
    panel.sound_button.click()
    app_model.library.path = tmp_path / "show.upglib"
    panel.sound_button.click()
    assert opened == [str(Path.home()), str(tmp_path)]


# --- 5: a bad field in a comparison ------------------------------------------------------------
def test_compare_with_a_bad_field_reports_it_like_train(qtbot, app_model, monkeypatch):
    from app.widgets.optimiser_panel import OptimiserPanel

    panel = OptimiserPanel(app_model)
    qtbot.addWidget(panel)
    started, errors = [], []
    monkeypatch.setattr(app_model.trainer, "compare", lambda *a, **k: started.append(a))
    app_model.errorRaised.connect(lambda m, d: errors.append((m, d)))

    def bad():
        raise ValueError("iterations: not a number")

    monkeypatch.setattr(panel.forms["enac"], "value", bad)
    panel.set_checked(["fast", "enac"])
    panel.compare()                                          # raised ValueError before the fix
    assert started == []
    assert errors and "enac settings: iterations: not a number" in errors[-1][0] and errors[-1][1]


# --- 4: nothing clipped at 1600x1000 ---------------------------------------------------------------
def _inside(widget, viewport) -> bool:
    """The widget lies wholly inside ``viewport`` horizontally (nothing cut at the dock's edge)."""
    left = widget.mapTo(viewport, QPoint(0, 0)).x()
    return left >= 0 and left + widget.width() <= viewport.width()


def _label_shows_all(label) -> bool:
    """A wrapping label is as tall as its wrapped text; a one-line one as wide as its text."""
    if label.wordWrap():
        return label.height() >= label.heightForWidth(label.width())
    doc = QTextDocument()
    doc.setDefaultFont(label.font())
    doc.setDocumentMargin(0)
    doc.setHtml(label.text())
    return doc.idealWidth() <= label.contentsRect().width()


def test_transport_fits_its_dock_without_a_scrollbar(window):
    area = window.docks["transport"].widget()
    assert (window.width(), window.height()) == (1600, 1000)
    assert not area.horizontalScrollBar().isVisible()
    for button in window.transport.reset_buttons.values():
        assert _inside(button, area.viewport())


def test_optimiser_presets_and_seed_fit_its_dock(qtbot, window):
    window.docks["optimiser"].raise_()
    area = window.docks["optimiser"].widget()
    qtbot.waitUntil(lambda: window.optimiser.isVisible(), timeout=WAIT_MS)
    qtbot.wait(50)
    assert not area.horizontalScrollBar().isVisible()
    for w in (*window.optimiser.preset_buttons.values(), window.optimiser.seed_spin, window.optimiser.train_button):
        assert _inside(w, area.viewport()), w


def test_comparison_table_shows_every_name_and_column(qtbot, window):
    from app.widgets.optimiser_panel import OptimiserPanel

    opt: OptimiserPanel = window.optimiser
    window.docks["optimiser"].raise_()
    qtbot.waitUntil(lambda: opt.table.isVisible(), timeout=WAIT_MS)
    for name in opt.names:        # every learner, with a slow time: the widest values there are
        opt._add_row(SimpleNamespace(optimizer=name, convergence_pct=100.0, mean_nrmse=26.61, median_nrmse=27.24,
                                     seconds=123.45))
    qtbot.wait(50)
    table, header = opt.table, opt.table.horizontalHeader()
    assert not table.horizontalScrollBar().isVisible()
    assert sum(header.sectionSize(c) for c in range(table.columnCount())) <= table.viewport().width()
    for c in range(table.columnCount()):
        assert header.sectionSize(c) >= table.sizeHintForColumn(c), (c, header.sectionSize(c))
        assert header.sectionSize(c) >= header.sectionSizeHint(c), c


def test_timeline_header_shows_its_whole_text(qtbot, window):
    from app.training import train_demo
    from core.optim.fast import FastSettings

    motion, _ = train_demo(window.model.profile, FastSettings(max_goals=4), 4.0, lambda info: True)
    window.model.add_motion(motion)
    window.model.select(motion.name)
    label = window.timeline.info_label
    qtbot.waitUntil(lambda: "Hold keeps" in label.text() or "Click to play" in label.text(), timeout=WAIT_MS)
    qtbot.wait(50)
    assert _label_shows_all(label), (label.width(), label.height())


def test_skeleton_file_field_is_wide_enough_to_read(window):
    edit = window.skeleton.argument_edit
    assert edit.width() >= 200
    assert edit.fontMetrics().horizontalAdvance(edit.placeholderText()) + 12 <= edit.width()


def test_a_lost_player_is_said_where_the_operator_looks(qtbot, app_model):
    # The watchdog held the robot, then eased it to rest, while the Transport still read "section: -
    # (mirror)" and the preview "mode: mirror": nothing said that the robot was moving on its own.
    from app.widgets.transport import TransportBar
    from core.playback.state import EngineState

    assert EngineState.player_lost.fget(SimpleNamespace(watchdog="ok")) == ""
    bar = TransportBar(app_model, lambda: None)
    qtbot.addWidget(bar)
    bar.show()
    for watchdog, said in (("hold", "PLAYER LOST: holding the pose"), ("easing", "PLAYER LOST: easing to rest")):
        app_model.host.engine = _engine(mode="mirror", section=None, watchdog=watchdog,
                                        player_lost=EngineState.player_lost.fget(SimpleNamespace(watchdog=watchdog)))
        bar.refresh(0)
        assert bar.section_label.text() == f"section: - (mirror): {said}"
    app_model.host.engine = _engine(mode="mirror", section=None, watchdog="ok", player_lost="")
    bar.refresh(0)
    assert bar.section_label.text() == "section: - (mirror)"
