"""The panels' drawing economy: the training panel draws many oscillator series as a few
plot items with fixed ranges, the servo table touches only changed cells, and the
training process runs below the GUI's priority from its first instruction."""

from __future__ import annotations

import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QObject, Signal  # noqa: E402

from app.training_process import CHILD_NICE, _lower_priority  # noqa: E402
from app.widgets.servo_panel import BAD, OK, ServoPanel  # noqa: E402
from app.widgets.training_panel import _COLOURS, MAX_POINTS, TrainingPanel  # noqa: E402
from core.optim.base import ProgressInfo, default_settings  # noqa: E402
from core.robot import load_profile  # noqa: E402


class _TrainingModel(QObject):
    """The signals and attributes the training panel reads from the app model."""

    trainingStarted = Signal(str)
    trainingProgress = Signal(object)
    trainingFinished = Signal(object)
    trainingEnded = Signal()

    def __init__(self):
        super().__init__()
        self.training_settings = default_settings("pso")

    def cancel_training(self) -> None:
        pass


def _info(k: int, joints: list[str]) -> ProgressInfo:
    return ProgressInfo("pso", k, 40.0 / (1 + k), {j: [0.5 + 0.01 * n, 1.0 + 0.01 * n] for n, j in enumerate(joints)},
                        {j: [10.0 + n + 0.01 * k, 5.0] for n, j in enumerate(joints)}, "pso", 30 * (k + 1))


def _redraw(panel: TrainingPanel) -> None:
    panel._last_redraw = 0.0
    for _ in range(3):  # one plot per call
        panel.refresh()


def test_training_panel_draws_all_series_with_few_items_and_steady_ranges(qtbot):
    model = _TrainingModel()
    panel = TrainingPanel(model)
    qtbot.addWidget(panel)
    joints = [spec.name for spec in load_profile("bioloid").joints]  # 18 joints x 2 harmonics x 2 kinds
    model.trainingStarted.emit("pso")
    for k in range(30):
        model.trainingProgress.emit(_info(k, joints))
    _redraw(panel)
    assert panel.n_series == 2 * 2 * len(joints)
    for kind, plot in (("f", panel.freq_plot), ("a", panel.amp_plot)):
        items = [it for it in plot.listDataItems() if it.xData is not None and len(it.xData)]
        assert 0 < len(items) <= len(_COLOURS)  # a few items, not one per series
        ys = np.concatenate([it.yData for it in items])
        finite = ys[np.isfinite(ys)]
        assert finite.size == 2 * len(joints) * 30  # every point of every series is drawn
        lo, hi = plot.getViewBox().viewRange()[1]
        assert lo <= finite.min() and finite.max() <= hi  # the range shows everything
    assert not panel.freq_plot.getViewBox().autoRangeEnabled()[1]
    ranges = [p.getViewBox().viewRange() for p in (panel.loss_plot, panel.freq_plot, panel.amp_plot)]
    assert ranges[0][0] == [0.0, 32.0]  # x grows in doublings
    for k in range(30, 32):  # a few more iterations move no range (each move rebuilds the axes)
        model.trainingProgress.emit(_info(k, joints))
    _redraw(panel)
    assert [p.getViewBox().viewRange() for p in (panel.loss_plot, panel.freq_plot, panel.amp_plot)] == ranges
    model.trainingProgress.emit(_info(32, joints))
    _redraw(panel)
    assert panel.loss_plot.getViewBox().viewRange()[0] == [0.0, 64.0]
    assert panel.title_label.text().startswith("Training pso")
    assert panel.progress_bar.maximum() == model.training_settings.budget
    assert panel.progress_bar.value() == 30 * 33


def test_the_loss_plot_ends_at_the_scored_result_and_empty_oscillator_plots_say_why(qtbot):
    # The fast learner reports its fit's own loss (4.38 % on the demo take) while the title gave the
    # scored 3.50 %; a motion without oscillators left both oscillator plots empty, unexplained.
    from app.training import TrainResult
    from core.optim.synthetic import synthetic_motion
    from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart

    model = _TrainingModel()
    panel = TrainingPanel(model)
    qtbot.addWidget(panel)
    model.trainingStarted.emit("fast")
    model.trainingProgress.emit(_info(0, ["r_elbow"]))
    scores = [SimpleNamespace(joint="r_elbow", nrmse=3.0, converged=True),
              SimpleNamespace(joint="l_elbow", nrmse=4.0, converged=True)]
    still = LearnedMotion((JointModel("r_elbow", DiscretePart(0.0, [0.0, 1.0], [0.0, 40.0]), RhythmicPart.empty()),),
                          omega=2 * np.pi, duration=2.0)
    model.trainingFinished.emit(TrainResult("fast", still, scores, 0.01))
    assert list(panel.result_point.yData) == [3.5] and "3.50 %" in panel.title_label.text()
    model.trainingEnded.emit()          # the end redraws every plot: the star stays in view
    _redraw(panel)
    lo, hi = panel.loss_plot.getViewBox().viewRange()[1]
    assert lo <= 3.5 <= hi
    assert "no oscillators" in panel.no_oscillators["f"].toPlainText()
    model.trainingStarted.emit("fast")                  # a new run clears both
    assert panel.result_point.xData is None or len(panel.result_point.xData) == 0
    model.trainingFinished.emit(TrainResult("fast", synthetic_motion(), scores, 0.01))
    assert panel.no_oscillators["a"].toPlainText() == ""


def test_training_panel_thins_long_runs(qtbot):
    model = _TrainingModel()
    panel = TrainingPanel(model)
    qtbot.addWidget(panel)
    model.trainingStarted.emit("pso")
    for k in range(3 * MAX_POINTS):
        model.trainingProgress.emit(_info(k, ["r_elbow"]))
    _redraw(panel)
    assert len(panel.losses) <= MAX_POINTS and panel.iterations[-1] == 3 * MAX_POINTS
    xs, ys = panel.series[("f", "r_elbow", 0)]
    assert len(xs) == len(ys) <= MAX_POINTS and xs[-1] == 3 * MAX_POINTS
    assert all(it.opts["symbol"] is None for it in panel.freq_plot.listDataItems())  # long runs: lines only


def test_training_panel_shows_a_one_report_run_as_dots(qtbot):
    # The fast learner reports once: drawn as a line alone, its one point was invisible.
    model = _TrainingModel()
    panel = TrainingPanel(model)
    qtbot.addWidget(panel)
    model.trainingStarted.emit("fast")
    model.trainingProgress.emit(_info(0, ["r_elbow", "l_elbow"]))
    _redraw(panel)
    assert panel.loss_curve.opts["symbol"] == "o" and len(panel.loss_curve.xData) == 1
    for plot in (panel.freq_plot, panel.amp_plot):
        drawn = [it for it in plot.listDataItems() if it.xData is not None and len(it.xData)]
        assert drawn and all(it.opts["symbol"] == "o" for it in drawn)
        lo, hi = plot.getViewBox().viewRange()[1]
        ys = np.concatenate([it.yData for it in drawn])
        assert lo <= np.nanmin(ys) and np.nanmax(ys) <= hi
    model.trainingFinished.emit(SimpleNamespace(optimizer="fast", seconds=0.034, scores=[]))
    assert panel.title_label.text().startswith("fast: trained in 34 ms")


@pytest.fixture
def app_model():
    from app.model import AppModel

    model = AppModel("bioloid", preview=False)  # no engine started: the table shows what _fill gets
    yield model
    model.shutdown()


def test_servo_table_touches_only_changed_cells(qtbot, app_model):
    panel = ServoPanel(app_model)
    qtbot.addWidget(panel)
    panel._timer.stop()  # only the readings below reach the table
    reading = {"answered": True, "position_deg": 12.5, "load": 0.1, "temperature_c": 40.0, "voltage_v": 11.1,
               "torque_on": True, "alarms": []}
    changed: list[tuple[int, int]] = []
    panel.table.itemChanged.connect(lambda item: changed.append((item.row(), item.column())))
    panel._fill(0, reading)
    assert panel.table.item(0, 2).text() == "12.5" and panel.table.item(0, 5).text() == "11.1"
    assert changed  # the first reading fills the row
    changed.clear()
    panel._fill(0, reading)
    assert changed == []  # the same reading again changes nothing on screen
    panel._fill(0, dict(reading, position_deg=13.0, voltage_v=13.5))
    assert sorted(set(changed)) == [(0, 2), (0, 5)]
    assert panel.table.item(0, 5).background().color() == BAD
    assert panel.table.item(0, 2).background().color() == OK


@pytest.mark.skipif(not hasattr(os, "setpriority"), reason="no setpriority on this platform")
def test_lower_priority_nices_another_process_at_once():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        _lower_priority(proc.pid)
        assert os.getpriority(os.PRIO_PROCESS, proc.pid) >= CHILD_NICE
        _lower_priority(proc.pid)  # idempotent: never nicer than needed, never an error
        assert os.getpriority(os.PRIO_PROCESS, proc.pid) == max(CHILD_NICE, os.getpriority(os.PRIO_PROCESS, 0))
    finally:
        proc.kill()
        proc.wait()
