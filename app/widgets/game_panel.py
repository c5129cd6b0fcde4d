"""The Game panel: mode, the spotter's live class scores, the last gestures, the Copy-me score, the
Command table and "Teach gesture", with figures big enough to read from 3 m away."""

from __future__ import annotations

import time

from PySide6.QtCore import QSignalBlocker, Qt
from PySide6.QtGui import QFont
from PySide6.QtWidgets import (QComboBox, QGridLayout, QHBoxLayout, QHeaderView, QLabel, QLineEdit, QListWidget,
                               QProgressBar, QPushButton, QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget)

from core.game.recogniser import NULL_CLASS
from core.game.spotter import GestureEvent
from core.game.vocabulary import STOP_RESPONSE

#: Point sizes: the last gesture and the score are read from across the room.
BIG_PT = 44
MEDIUM_PT = 20
NO_RESPONSE = "(nothing)"
STOP_TEXT = "STOP (ease to rest)"
#: Events kept in the list.
MAX_EVENTS = 8


def _font(points: int, bold: bool = True) -> QFont:
    f = QFont()
    f.setPointSize(points)
    f.setBold(bold)
    return f


def event_line(item, now: float | None = None) -> str:
    """``14:03:27  wave (100 %) -> played 'bow'``: the time of day it was spotted (``now``, epoch
    seconds; default the present), since the event's own times are the source's clock (a
    tracker's monotonic seconds mean nothing to an operator)."""
    event = item if isinstance(item, GestureEvent) else item.event
    line = f"{time.strftime('%H:%M:%S', time.localtime(now))}  {event.name} ({100 * event.confidence:.0f} %)"
    return line if isinstance(item, GestureEvent) else f"{line} -> {item.response_text()}"


class GamePanel(QWidget):
    """Parameters: the :class:`app.game_model.GameModel`."""

    def __init__(self, game, parent=None):
        super().__init__(parent)
        self.game = game
        layout = QVBoxLayout(self)

        top = QHBoxLayout()
        self.mode_box = QComboBox()
        self.mode_box.addItems(["off", "command", "copy", "free"])
        self.mode_box.setFont(_font(MEDIUM_PT))
        self.mode_box.currentTextChanged.connect(self._mode_picked)
        self.status = QLabel(game.status)
        top.addWidget(QLabel("Mode"))
        top.addWidget(self.mode_box)
        top.addWidget(self.status, 1)
        layout.addLayout(top)

        self.last_gesture = QLabel("-")
        self.last_gesture.setFont(_font(BIG_PT))
        self.last_gesture.setAlignment(Qt.AlignCenter)
        self.last_gesture.setObjectName("lastGesture")
        layout.addWidget(self.last_gesture)
        self.score = QLabel("")
        self.score.setFont(_font(BIG_PT))
        self.score.setAlignment(Qt.AlignCenter)
        layout.addWidget(self.score)
        self.breakdown = QLabel("")
        self.breakdown.setFont(_font(MEDIUM_PT, bold=False))
        self.breakdown.setWordWrap(True)
        layout.addWidget(self.breakdown)

        self.bars_box = QGridLayout()
        self.bars: dict[str, QProgressBar] = {}
        layout.addLayout(self.bars_box)
        self.high_scores = QLabel("")
        self.high_scores.setFont(_font(MEDIUM_PT - 6, bold=False))
        layout.addWidget(self.high_scores)
        self.events = QListWidget()
        self.events.setFont(_font(MEDIUM_PT - 6, bold=False))
        layout.addWidget(self.events)

        self.table = self._command_table()
        layout.addWidget(self.table)

        teach = QHBoxLayout()
        self.teach_name = QLineEdit()
        self.teach_name.setPlaceholderText("new gesture name")
        self.teach_button = QPushButton("Record take")
        self.teach_button.setCheckable(True)
        self.teach_button.toggled.connect(self._teach_toggled)
        self.demo_button = QPushButton("Use demo gestures")
        self.demo_button.clicked.connect(game.teach_demo_vocabulary)
        self.round_button = QPushButton("Copy-me round")
        self.round_button.clicked.connect(self._start_round)
        for w in (self.teach_name, self.teach_button, self.demo_button, self.round_button):
            teach.addWidget(w)
        layout.addLayout(teach)

        game.vocabularyChanged.connect(self.refresh_vocabulary)
        game.app.libraryChanged.connect(self.refresh_vocabulary)
        game.trainingChanged.connect(self.status.setText)
        game.scoresChanged.connect(self.show_scores)
        game.eventSpotted.connect(self.show_event)
        game.copyScore.connect(self.show_copy_score)
        game.roundChanged.connect(self.show_round)
        game.modeChanged.connect(self._mode_shown)
        game.teachingChanged.connect(self._teaching)
        self.refresh_vocabulary()
        self.show_high_scores()

    @classmethod
    def for_app(cls, app_model, settings) -> "GamePanel":
        """The panel with its own :class:`GameModel` (stopped when the application quits)."""
        from PySide6.QtWidgets import QApplication

        from app.game_model import GameModel

        game = GameModel(app_model, settings)
        panel = cls(game)
        game.setParent(panel)
        if QApplication.instance() is not None:
            QApplication.instance().aboutToQuit.connect(game.shutdown)
        panel.destroyed.connect(lambda *_: game._stop.set())
        return panel

    # --- vocabulary / Command table ----------------------------------------------------------
    @staticmethod
    def _command_table() -> QTableWidget:
        """Gesture / takes / response, none clipped: the takes and response columns take their
        content's width (the response combo's longest item) and the gesture column the rest."""
        table = QTableWidget(0, 3)
        table.setHorizontalHeaderLabels(["gesture", "takes", "response"])
        table.setWordWrap(False)   # "punch (either hand)" on one line, not two
        header = table.horizontalHeader()
        header.setSectionResizeMode(0, QHeaderView.Stretch)
        header.setSectionResizeMode(1, QHeaderView.ResizeToContents)
        header.setSectionResizeMode(2, QHeaderView.ResizeToContents)
        return table

    def refresh_vocabulary(self) -> None:
        vocab = self.game.vocabulary
        motions = [NO_RESPONSE, STOP_TEXT] + self.game.app.library.names()
        self.table.setRowCount(len(vocab.classes))
        for row, cls in enumerate(vocab.classes):
            self.table.setItem(row, 0, QTableWidgetItem(cls.name + (" (either hand)" if cls.symmetric else "")))
            self.table.setItem(row, 1, QTableWidgetItem(str(len(cls.takes))))
            # Each row keeps its drop-down, updated in place with its signal blocked: rebuilt on every
            # change (twice: two signals), from inside its own signal, the old ones stayed drawn over
            # the table and a pick in row 1 bound another row's gesture.
            box = self.table.cellWidget(row, 2)
            placed = isinstance(box, QComboBox)
            if not placed:
                box = QComboBox()
                box.setSizeAdjustPolicy(QComboBox.AdjustToContents)   # the column sizes to its longest item
                box.currentTextChanged.connect(lambda text, b=box: self._bind(b.property("gesture"), text))
            box.setProperty("gesture", cls.name)
            current = STOP_TEXT if cls.response == STOP_RESPONSE else (cls.response or NO_RESPONSE)
            with QSignalBlocker(box):
                if [box.itemText(i) for i in range(box.count())] != motions:
                    box.clear()
                    box.addItems(motions)
                box.setCurrentText(current if current in motions else NO_RESPONSE)
            if not placed:
                self.table.setCellWidget(row, 2, box)        # with its items: the column takes their width
        self.table.resizeColumnToContents(2)     # a new motion name may be the longest item
        names = [c.name for c in vocab.classes] + [NULL_CLASS]
        for name in list(self.bars):
            if name not in names:
                bar = self.bars.pop(name)
                bar.setParent(None)
        for i, name in enumerate(names):
            if name not in self.bars:
                bar = QProgressBar()
                bar.setRange(0, 100)
                bar.setFormat(("no gesture" if name == NULL_CLASS else name) + "  %p %")
                bar.setFont(_font(MEDIUM_PT - 4))
                self.bars[name] = bar
            self.bars_box.addWidget(self.bars[name], i, 0)

    def _bind(self, gesture: str, text: str) -> None:
        response = None if text == NO_RESPONSE else STOP_RESPONSE if text == STOP_TEXT else text
        self.game.set_binding(gesture, response)

    # --- live figures ----------------------------------------------------------------------------
    def show_scores(self, scores: dict) -> None:
        for name, value in scores.items():
            bar = self.bars.get(name)
            if bar is not None:
                bar.setValue(int(round(100 * value)))

    def show_event(self, item) -> None:
        event = item if isinstance(item, GestureEvent) else item.event
        self.last_gesture.setText(f"{event.name}  {100 * event.confidence:.0f} %")
        self.events.insertItem(0, event_line(item))
        while self.events.count() > MAX_EVENTS:
            self.events.takeItem(self.events.count() - 1)

    def show_copy_score(self, score) -> None:
        self.score.setText(f"{score.total:.0f} / 100")
        self.breakdown.setText("  ".join(f"{j} {v:.0f}" for j, v in score.per_joint.items()))

    def show_high_scores(self) -> None:
        table = self.game.high_scores()[:3]
        self.high_scores.setText("high scores: " + "   ".join(
            f"{i + 1}. {e['player']} {e['total']:.0f}" for i, e in enumerate(table)) if table else "")

    def show_round(self, rnd) -> None:
        self.show_high_scores()
        done = len(rnd.scores)
        self.status.setText(f"round: {done} of {len(rnd.motions)} motions, total {rnd.total:.0f}"
                            + (f" - next: {rnd.current}" if rnd.current else " - over"))

    # --- controls -------------------------------------------------------------------------------
    def _mode_picked(self, mode: str) -> None:
        if mode == self.game.mode:
            return
        if mode == "copy":      # Copy me is a round: the same as its button
            self._start_round()
        else:
            self.game.set_mode(mode)
        self._mode_shown(self.game.mode)   # a refused choice shows the mode in force

    def _mode_shown(self, mode: str) -> None:
        if self.mode_box.currentText() != mode:
            self.mode_box.blockSignals(True)
            self.mode_box.setCurrentText(mode)
            self.mode_box.blockSignals(False)

    def _teach_toggled(self, on: bool) -> None:
        if on:
            name = self.teach_name.text().strip()
            try:
                self.game.start_take(name)
            except ValueError as exc:
                self.game.app.report_error(str(exc))
                self.teach_button.setChecked(False)
        else:
            count = self.game.stop_take()
            self.status.setText(f"{count} takes" if count else "take too short: not kept")

    def _teaching(self, name: str, frames: int) -> None:
        self.teach_button.setText(f"Stop ({frames} frames)" if name else "Record take")

    def _start_round(self) -> None:
        motions = [m.name for m in self.game.app.library if m.model is not None][:3]
        if not motions:
            self.game.app.report_error("copy me needs learned motions in the library")
            return
        self.game.start_round(motions)
