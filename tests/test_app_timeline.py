"""The motion timeline (every joint, sections, the rollout past the demonstration, playhead,
click to seek), per-joint trims saved with the motion and reloaded, and Hold / Finish."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QPointF, QSettings, Qt  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from app.model import AppModel  # noqa: E402
from app.widgets.timeline import CONTINUE_FACTOR  # noqa: E402
from core.io.library import Library  # noqa: E402
from core.io.library.codec import SCHEMA_VERSION  # noqa: E402
from core.upg.rollout import rollout_motion  # noqa: E402
from core.upg.trims import JointTrim, apply_trims, trims_from_dict  # noqa: E402

WAIT_MS = 60000


@pytest.fixture(scope="module")
def demo_motion():
    from app.training import train_demo
    from core.optim.fast import FastSettings
    from core.robot import load_profile

    motion, _ = train_demo(load_profile("bioloid"), FastSettings(max_goals=4), 4.0, lambda info: True)
    return motion


@pytest.fixture
def window(qtbot, tmp_path, demo_motion):
    import copy

    model = AppModel("bioloid", preview=False)
    win = MainWindow(model, QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat))
    win.show()
    qtbot.waitExposed(win)
    model.add_motion(copy.deepcopy(demo_motion))
    yield win
    win.shutdown()
    win.close()


def _lanes(curve) -> int:
    """Series drawn by one NaN-separated item."""
    x = curve.xData
    return 0 if x is None or len(x) == 0 else int(np.sum(np.isnan(x)))


def test_every_joint_sections_and_the_rollout_past_the_demonstration(window, demo_motion):
    tl = window.timeline
    model = demo_motion.model
    assert tl.shown_motion == demo_motion.name
    # the joints that move have a lane each, in the profile's order; the still ones only on request
    t, roll, _ = tl._rollout(demo_motion)
    moving = [n for k, n in enumerate(tl.joint_names) if np.nanmax(roll[:, k]) - np.nanmin(roll[:, k]) >= 1.0]
    assert 0 < len(moving) < 18 and tl.lane_names == moving
    assert _lanes(tl.rollout_curve) == _lanes(tl.demo_curve) == len(moving)
    ticks = [label for _, label in tl.plot.getAxis("left")._tickLevels[0]]
    assert ticks == moving and f"{18 - len(moving)} still joints not drawn" in tl.info_label.text()
    tl.still_box.setChecked(True)
    assert _lanes(tl.rollout_curve) == len(model.joints) == 18
    assert _lanes(tl.demo_curve) == 18 and tl.lane_names == tl.joint_names
    assert "still joint" not in tl.info_label.text()
    x_roll, x_demo = tl.rollout_curve.xData, tl.demo_curve.xData
    assert np.nanmax(x_roll) > 1.9 * model.duration         # goes on past the demonstration ...
    assert np.nanmax(x_demo) <= model.duration + 1e-6        # ... which ends at its duration
    assert tl.end_line.value() == pytest.approx(model.duration)
    names = [item.toPlainText() for item in tl._regions if hasattr(item, "toPlainText")]
    assert names == [s.name for s in model.sections] + ["continues"]
    assert tl.plot.viewRange()[0][1] == pytest.approx(CONTINUE_FACTOR * model.duration)


def test_playhead_follows_playback_and_a_click_seeks(qtbot, window, demo_motion):
    win, model, tl = window, window.model, window.timeline
    model.connect_servos(None)
    qtbot.waitUntil(lambda: model.engine is not None and not model.connecting, timeout=WAIT_MS)
    model.play_selected(loop=True)
    qtbot.waitUntil(lambda: model.engine.state.mode == "play", timeout=WAIT_MS)
    qtbot.waitUntil(lambda: tl.playhead.isVisible(), timeout=WAIT_MS)
    assert 0.0 <= tl.playhead.value() <= CONTINUE_FACTOR * demo_motion.model.duration
    # A click at t = 0.8 duration in the plot: the motion plays from there.
    t = 0.8 * demo_motion.model.duration
    vb = tl.plot.getPlotItem().vb
    scene = vb.mapViewToScene(QPointF(t, len(tl.lane_names) / 2))
    view = tl.plot.mapFromScene(scene)
    model.engine.stop().result(10)
    qtbot.waitUntil(lambda: model.engine.state.mode != "play", timeout=WAIT_MS)
    qtbot.mouseClick(tl.plot.viewport(), Qt.LeftButton, pos=view)
    qtbot.waitUntil(lambda: model.engine.state.mode == "play", timeout=WAIT_MS)
    st = model.engine.state
    assert st.motion == demo_motion.name and st.motion_time >= t - 0.3


def test_trims_from_the_timeline_are_saved_and_reloaded(qtbot, window, tmp_path):
    win, model, tl = window, window.model, window.timeline
    tl.trim_joint.setCurrentText("r_elbow")
    tl.offset_spin.setValue(10.0)
    tl.gain_spin.setValue(0.5)
    tl.trim_joint.setCurrentText("l_elbow")
    tl.mute_box.setChecked(True)
    motion = model.selected_motion()
    assert motion.trims == {"r_elbow": JointTrim(10.0, 0.5, False), "l_elbow": JointTrim(0.0, 1.0, True)}
    tl.still_box.setChecked(True)
    assert model.dirty and _lanes(tl.rollout_curve) == 17          # the muted joint is not played
    path = tmp_path / "trimmed.upglib"
    assert model.save_library(path)
    with zipfile.ZipFile(path) as z:
        doc = json.loads(z.read("library.json"))
    assert doc["schema_version"] == SCHEMA_VERSION       # an optional field: no schema change
    assert doc["motions"][0]["trims"]["r_elbow"] == {"offset_deg": 10.0, "gain": 0.5, "mute": False}
    again = Library.load(path)
    assert again.get(motion.name).trims == motion.trims
    model.new_library()
    assert model.open_library(path)
    tl.trim_joint.setCurrentText("r_elbow")
    assert tl.offset_spin.value() == 10.0 and tl.gain_spin.value() == 0.5
    qtbot.mouseClick(tl.reset_trims_button, Qt.LeftButton)
    assert model.selected_motion().trims == {}


def test_trims_shift_scale_and_mute_the_rollout(demo_motion):
    model = demo_motion.model
    trims = {"r_elbow": JointTrim(offset_deg=12.0), "r_shoulder_pitch": JointTrim(gain=0.0),
             "l_elbow": JointTrim(mute=True)}
    trimmed = apply_trims(model, trims)
    t = np.arange(0.0, model.duration, 0.05)
    a, b = rollout_motion(model, t), rollout_motion(trimmed, t)
    names, tnames = list(model.joint_names), list(trimmed.joint_names)
    k, tk = names.index("r_elbow"), tnames.index("r_elbow")
    assert np.allclose(b[:, tk] - a[:, k], 12.0, atol=1e-6)            # the whole path moves
    assert "l_elbow" not in tnames                                       # holds rest
    osc = trimmed.joint("r_shoulder_pitch").rhythmic.amplitudes
    assert np.all(osc == 0.0)                                            # no wave, posture kept
    assert np.array_equal(trimmed.joint("r_shoulder_pitch").discrete.goals,
                          model.joint("r_shoulder_pitch").discrete.goals)
    assert apply_trims(model, {}) is model


def test_bad_trims_in_a_file_name_the_joint_and_field():
    with pytest.raises(ValueError, match="r_elbow.*gain"):
        trims_from_dict({"r_elbow": {"offset_deg": 0.0, "gain": 99.0, "mute": False}})
    with pytest.raises(ValueError, match="l_knee"):
        trims_from_dict({"l_knee": {"offset": 1.0}})


def _wait_engine(qtbot, model, predicate, what: str) -> None:
    """Wait for the app's engine state to satisfy ``predicate``; on a timeout say what it was doing."""
    try:
        qtbot.waitUntil(lambda: predicate(model.engine.state), timeout=WAIT_MS)
    except Exception:
        st = model.engine.state
        raise AssertionError(f"waiting for {what}: {st.summary()}; faults: "
                             f"{[f.message for f in st.faults]}; errors: {[e.message for e in model.errors.entries]}") from None


def test_hold_keeps_the_loop_and_finish_plays_the_outro(qtbot, window, demo_motion):
    model, tr = window.model, window.transport
    assert demo_motion.model.has_loop
    model.connect_servos(None)
    qtbot.waitUntil(lambda: model.engine is not None and not model.connecting, timeout=WAIT_MS)
    model.play_selected(loop=False)
    qtbot.mouseClick(tr.hold_button, Qt.LeftButton)
    assert tr.hold_button.isChecked()
    _wait_engine(qtbot, model, lambda st: st.holding and st.section == "loop", "holding the loop")
    loop_end = demo_motion.model.section("loop").end
    # Held: still in the loop well after the demonstration's loop ended.
    _wait_engine(qtbot, model, lambda st: (st.motion_time or 0.0) > loop_end + 1.0, "held past the loop's end")
    assert model.engine.state.section == "loop"
    qtbot.mouseClick(tr.finish_button, Qt.LeftButton)
    assert not tr.hold_button.isChecked()
    _wait_engine(qtbot, model, lambda st: st.section in ("outro", "return", "end"), "into the outro")
    assert not model.engine.state.holding


def test_hold_after_stop_says_nothing_is_playing(qtbot, window, demo_motion, monkeypatch):
    # The last motion asked to play was taken as playing after Stop: Hold stayed pressed a second
    # and said nothing.
    import app.engine_control as engine_control

    model, tr = window.model, window.transport
    messages = []
    model.statusMessage.connect(messages.append)
    model.connect_servos(None)
    qtbot.waitUntil(lambda: model.engine is not None and not model.connecting, timeout=WAIT_MS)
    model.play_selected(loop=True)
    _wait_engine(qtbot, model, lambda st: st.mode == "play", "playing")
    model.stop()
    _wait_engine(qtbot, model, lambda st: st.mode != "play", "stopped")
    monkeypatch.setattr(engine_control, "PLAY_START_S", 0.0, raising=False)   # asked long enough ago
    qtbot.mouseClick(tr.hold_button, Qt.LeftButton)
    assert not tr.hold_button.isChecked()
    assert any("nothing is playing" in m for m in messages), messages


def test_hold_on_a_motion_without_a_loop_says_so_and_does_not_stay_pressed(qtbot, window, demo_motion):
    import copy

    from core.optim import fit
    from core.trajectory import JointTrajectory

    model, tr = window.model, window.transport
    messages = []
    model.statusMessage.connect(messages.append)
    qtbot.mouseClick(tr.hold_button, Qt.LeftButton)                    # nothing playing yet
    assert not tr.hold_button.isChecked()
    assert any("nothing is playing" in m for m in messages), messages
    # a reach: raise, hold, lower; no rhythm, so no loop to hold
    t = np.arange(60) / 15.0
    up = np.clip((t - 0.8) / 0.6, 0, 1) * (1 - np.clip((t - 2.8) / 0.6, 0, 1))
    reach = copy.deepcopy(demo_motion)
    reach.name = "reach"
    reach.model = fit(JointTrajectory(t, (20 + 90 * up)[:, None], ("r_shoulder_pitch",), source="reach"), "fast")
    assert not reach.model.has_loop
    model.add_motion(reach)
    model.document.select("reach")
    model.connect_servos(None)
    qtbot.waitUntil(lambda: model.engine is not None and not model.connecting, timeout=WAIT_MS)
    model.play_selected(loop=False)
    _wait_engine(qtbot, model, lambda st: st.mode == "play", "playing the reach")
    qtbot.mouseClick(tr.hold_button, Qt.LeftButton)
    assert not tr.hold_button.isChecked()
    assert any("'reach' has no loop section" in m for m in messages), messages


def test_past_an_open_loop_the_timeline_draws_what_hold_plays(qtbot, window, demo_motion):
    # A loop that runs to the end, through a lowering: the rollout past the end waved on at the
    # lowered goals, where Hold waves at the loop's steady posture (core.upg.held)
    import copy

    from core.upg.held import held_output
    from tests.test_upg_held_cycle import wave_then_lowering

    model, tl = window.model, window.timeline
    opened = copy.deepcopy(demo_motion)
    opened.name = "wave then lower"
    opened.model = wave_then_lowering()
    model.add_motion(opened)
    model.document.select("wave then lower")
    qtbot.waitUntil(lambda: tl.shown_motion == "wave then lower", timeout=WAIT_MS)
    t, cols, _ = tl._rollout(opened)
    names = list(tl.joint_names)
    profile = model.profile
    held = held_output(opened.model, t, dict(zip(profile.joint_names, profile.max_speed_dps.tolist())))
    played = rollout_motion(opened.model, t)
    after = t > opened.model.duration + 2.0
    for j, name in enumerate(opened.model.joint_names):
        np.testing.assert_allclose(cols[:, names.index(name)], held[:, j])
    shoulder = names.index("r_shoulder_pitch")
    assert np.all(np.abs(cols[after, shoulder] - 100.0) < 2.0)                       # raised, as it waved
    assert np.all(np.abs(played[after, 0] - 15.0) < 1.0)                              # not the lowered end
