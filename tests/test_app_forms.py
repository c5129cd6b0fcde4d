"""Learner forms for people (default learner, labels with units, tooltips from the docstrings,
presets, progress text) and the remembered choices (learner, fields, sliders, traces)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings, Qt  # noqa: E402
from PySide6.QtWidgets import QCheckBox  # noqa: E402

from app.learner_presets import PRESETS, apply_preset, preset_changes  # noqa: E402
from app.main_window import MainWindow  # noqa: E402
from app.model import AppModel  # noqa: E402
from app.settings_help import settings_help  # noqa: E402
from core.optim.base import ProgressInfo, default_settings, learners  # noqa: E402


def _window(path) -> MainWindow:
    model = AppModel("bioloid", preview=False)
    win = MainWindow(model, QSettings(str(path), QSettings.IniFormat))
    win.show()
    return win


@pytest.fixture
def window(qtbot, tmp_path):
    win = _window(tmp_path / "settings.ini")
    yield win
    win.shutdown()
    win.close()


def test_the_fast_learner_is_the_default(window):
    assert window.optimiser.current_method() == "fast"
    assert window.optimiser.method_combo.itemData(0) == "fast"


def test_every_field_has_a_label_with_units_and_a_tooltip_from_the_docstring(window):
    for name in learners():
        form = window.optimiser.forms[name]
        settings = default_settings(name)
        helps = settings_help(settings)
        for f in dataclasses.fields(settings):
            label, editor = form.labels[f.name].text(), form.editors[f.name]
            if not isinstance(editor, QCheckBox):
                assert label.endswith(")") and "(" in label, f"{name}.{f.name}: no unit in {label!r}"
            assert label != f.name or "_" not in f.name
            tip = editor.toolTip()
            assert f.name in tip and helps[f.name].tooltip == tip
            # The tooltip's text is the docstring's, not the field name again.
            assert len(tip.split("<br>", 1)[1]) > 10, f"{name}.{f.name}"


def test_a_grouped_docstring_entry_gives_each_name_its_own_text():
    helps = settings_help(default_settings("fast"))
    assert "stiffness" in helps["b"].tooltip and "soft-start" in helps["d"].tooltip.lower()
    assert "stiffness" not in helps["d"].tooltip
    assert helps["b"].unit == "1/s" and helps["dt"].unit == "s" and helps["f_min_hz"].unit == "Hz"


@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_fits_every_learner(preset):
    for name in learners():
        settings = apply_preset(preset, name)       # raises on a field the learner lacks
        for key, value in preset_changes(preset, name).items():
            assert getattr(settings, key) == value


def test_preset_buttons_fill_the_form_and_defaults_restore_it(qtbot, window):
    opt = window.optimiser
    opt.set_method("pso")
    qtbot.mouseClick(opt.preset_buttons["accurate"], Qt.LeftButton)
    assert opt.settings_for("pso").budget == apply_preset("accurate", "pso").budget
    qtbot.mouseClick(opt.preset_buttons["defaults"], Qt.LeftButton)
    assert opt.settings_for("pso") == default_settings("pso")


def test_learner_fields_sliders_and_traces_are_remembered(qtbot, tmp_path):
    path = tmp_path / "settings.ini"
    win = _window(path)
    opt, tr = win.optimiser, win.transport
    opt.set_method("enac")
    opt.forms["enac"].set_field("iterations", 7)
    tr.sliders["amplitude"].setValue(150)
    tr.offset_joint.setCurrentText("r_elbow")
    tr.sliders["offset"].setValue(12)
    win.plots.toggles["commanded"].setChecked(False)
    win.shutdown()
    win.close()
    again = _window(path)
    try:
        assert again.optimiser.current_method() == "enac"
        assert again.optimiser.settings_for("enac").iterations == 7
        assert again.transport.sliders["amplitude"].value() == 150
        offsets = again.transport.offsets
        assert offsets[again.transport.joint_names.index("r_elbow")] == 12 and np.count_nonzero(offsets) == 1
        assert not again.plots.toggles["commanded"].isChecked()
    finally:
        again.shutdown()
        again.close()


def test_offset_is_per_joint_and_sliders_reset(qtbot, window, monkeypatch):
    sent = []
    monkeypatch.setattr(window.model, "set_modulation", lambda what, value: sent.append((what, value)))
    tr = window.transport
    tr.offset_joint.setCurrentText("l_shoulder_roll")
    tr.sliders["offset"].setValue(-8)
    what, value = sent[-1]
    i = tr.joint_names.index("l_shoulder_roll")
    assert what == "offset" and value.shape == (18,) and value[i] == -8 and np.count_nonzero(value) == 1
    tr.offset_joint.setCurrentText("r_knee")          # another joint: its own offset (0) is shown
    assert tr.sliders["offset"].value() == 0
    tr.sliders["tempo"].setValue(150)
    qtbot.mouseClick(tr.reset_buttons["tempo"], Qt.LeftButton)
    assert tr.sliders["tempo"].value() == 100 and sent[-1] == ("tempo", 1.0)
    qtbot.mouseClick(tr.reset_offsets_button, Qt.LeftButton)
    assert sent[-1][0] == "offset" and not np.any(sent[-1][1])


def test_trace_toggles_hide_a_trace_and_leave_the_others(qtbot, window):
    model, plots = window.model, window.plots
    for _ in range(5):
        model.telemetry.append(np.zeros(18), np.ones(18), np.full(18, 2.0))
    plots.toggles["commanded"].setChecked(False)
    plots.refresh()
    for curves in plots.curves:
        assert not curves["commanded"].isVisible() and curves["commanded"].xData is None or \
            len(curves["commanded"].xData) == 0
        assert curves["learned"].isVisible() and len(curves["learned"].xData) == 5
    # Drawn underneath the others when shown.
    assert plots.curves[0]["commanded"].zValue() < plots.curves[0]["learned"].zValue()


def test_progress_text_says_what_runs_and_how_a_comparison_ended(window):
    model, panel = window.model, window.training
    model.trainingStarted.emit("comparison: fast, pso")
    model.trainingProgress.emit(ProgressInfo("pso", 3, 12.0, stage="joint r_elbow"))
    panel._last_redraw = 0.0
    panel.refresh()
    assert panel.title_label.text().startswith("Comparing (fast, pso): now pso")
    model.training_outcome = "finished"
    model.trainingEnded.emit()
    for _ in range(4):
        panel.refresh()
    assert panel.title_label.text().startswith("Comparison finished")
    assert "iteration" not in panel.title_label.text()
