"""The motion timeline: the joints of the selected motion over its whole duration.

One lane per joint that moves (each scaled to its own range; *still joints*
adds the others, which a motion of the arms leaves flat), the demonstration (grey)
under the learned rollout (blue); the rollout runs on past the end of the
demonstration (to :data:`CONTINUE_FACTOR` times its length, ``core.upg.rollout``;
for a loop that runs to the end, the player with the loop held, ``core.upg.held``)
so the puppeteer sees whether the wave goes on; the motion's sections (intro,
loop, outro) are shaded; a playhead follows playback; a click seeks (plays the
motion from that time, on the preview and on the servos when connected, through
the safety layer like any play); per-joint trims (offset, gain, mute) below,
saved with the motion in the library.

Drawing: the lanes of each kind are one pyqtgraph item (NaN-separated,
``connect="finite"``), redrawn only when the motion or its trims change; the
playhead is one line moved by the window's frame timer while the panel shows.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QHBoxLayout, QLabel, QPushButton, QSizePolicy,
                               QVBoxLayout, QWidget)

from core.upg.sections import describe_sections
from core.upg.trims import JointTrim

#: The rollout is drawn to this many times the demonstration's length.
CONTINUE_FACTOR = 2.0
#: Samples per second of the drawn rollout.
SAMPLE_HZ = 30.0
#: A joint whose demonstration and rollout both span less than this (degrees) is still: no lane of
#: its own unless *still joints* is on (12 flat leg lanes squeezed an arm motion's 6 into a third
#: of the panel, with labels too small to read).
STILL_RANGE_DEG = 1.0
#: Up to this many lanes (each tall enough for a line) the joint labels use the panel's font; more get a smaller one.
FULL_FONT_LANES = 8
_SECTION_BRUSHES = {"intro": (46, 125, 50, 40), "loop": (21, 101, 192, 40), "outro": (239, 108, 0, 45)}


#: The playhead moves on every PLAYHEAD_EVERY-th frame of the window's 30 Hz timer.
PLAYHEAD_EVERY = 2


class TimelinePanel(QWidget):
    """Shows ``model.selected_motion()``; trims go through ``model.set_trim``."""

    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.joint_names = list(model.profile.joint_names)
        self.plot = pg.PlotWidget()
        self.plot.setMouseEnabled(False, False)
        self.plot.setMenuEnabled(False)
        self.plot.hideButtons()
        self.plot.setLabel("bottom", "motion time", units="s")
        self.plot.setMinimumHeight(120)
        self.plot.disableAutoRange()
        #: The joints drawn, top to bottom (profile order).
        self.lane_names: list[str] = list(self.joint_names)
        self._small_font = self.font()
        self._small_font.setPointSizeF(max(6.0, self._small_font.pointSizeF() * 0.75))
        self._set_lanes(self.lane_names)
        self.plot.getAxis("left").setWidth(max(self.fontMetrics().horizontalAdvance(n) for n in self.joint_names) + 8)
        self.demo_curve = self.plot.plot([], [], pen=pg.mkPen("#9e9e9e", width=1), connect="finite")
        self.rollout_curve = self.plot.plot([], [], pen=pg.mkPen("#1565c0", width=1), connect="finite")
        self.demo_curve.setZValue(1)
        self.rollout_curve.setZValue(2)
        self.end_line = pg.InfiniteLine(angle=90, pen=pg.mkPen("#424242", width=1, style=Qt.DashLine))
        self.playhead = pg.InfiniteLine(angle=90, pen=pg.mkPen("#c62828", width=2))
        self.playhead.setZValue(10)
        self.plot.addItem(self.end_line)
        self.plot.addItem(self.playhead)
        self.playhead.hide()
        self.end_line.hide()
        self._regions: list = []
        self.info_label = QLabel("Select a trained motion to see it here.")
        # A long line never widens the window: it wraps at the dock's edge (cut there, it lost the
        # end of the sentence, "...Hold keeps"); the full text is the tooltip too.
        self.info_label.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Preferred)
        self.info_label.setWordWrap(True)

        self.trim_joint = QComboBox()
        self.trim_joint.addItems(self.joint_names)
        self.offset_spin = QDoubleSpinBox()
        self.offset_spin.setRange(-45.0, 45.0)
        self.offset_spin.setSuffix(" deg")
        self.offset_spin.setSingleStep(1.0)
        self.offset_spin.setToolTip("moves the joint's whole path (every goal) by this many degrees")
        self.gain_spin = QDoubleSpinBox()
        self.gain_spin.setRange(0.0, 2.0)
        self.gain_spin.setSingleStep(0.1)
        self.gain_spin.setValue(1.0)
        self.gain_spin.setSuffix(" x")
        self.gain_spin.setToolTip("scales the joint's oscillation (its wave), not its posture")
        self.mute_box = QCheckBox("mute")
        self.mute_box.setToolTip("the joint holds the rest pose while this motion plays")
        self.reset_trims_button = QPushButton("Reset trims")
        self.still_box = QCheckBox("still joints")
        self.still_box.setToolTip("also draw the joints that do not move in this motion (flat lanes)")
        trims = QHBoxLayout()
        trims.addWidget(QLabel("Trim joint:"))
        trims.addWidget(self.trim_joint)
        trims.addWidget(QLabel("offset"))
        trims.addWidget(self.offset_spin)
        trims.addWidget(QLabel("gain"))
        trims.addWidget(self.gain_spin)
        trims.addWidget(self.mute_box)
        trims.addWidget(self.reset_trims_button)
        trims.addStretch(1)
        trims.addWidget(self.still_box)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.setSpacing(2)
        layout.addWidget(self.info_label)
        layout.addWidget(self.plot, 1)
        layout.addLayout(trims)

        self.shown_motion: str | None = None
        self.redraws = 0
        self.duration = 0.0
        self._editing = False
        self.trim_joint.currentIndexChanged.connect(self._show_trim)
        for signal in (self.offset_spin.valueChanged, self.gain_spin.valueChanged, self.mute_box.toggled):
            signal.connect(self._trim_edited)
        self.reset_trims_button.clicked.connect(self._reset_trims)
        self.still_box.toggled.connect(lambda _on: self.rebuild())
        self.plot.scene().sigMouseClicked.connect(self._clicked)
        model.selectionChanged.connect(lambda _: self.rebuild())
        model.libraryChanged.connect(self.rebuild)
        self.rebuild()

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt's name
        super().resizeEvent(event)
        self._fit_info()
        self._lane_font()

    def _fit_info(self) -> None:
        """The note's wrapped height is the panel's minimum: in a short dock the panel scrolls.

        Counted as one line, the wrapped note pushed the plot down under the trims row, whose
        labels (dark on the black plot) could not be read (1366x768, first run).
        """
        needed = self.info_label.heightForWidth(max(self.info_label.width(), 1))
        if needed > 0 and needed != self.info_label.minimumHeight():
            self.info_label.setMinimumHeight(needed)

    # --- data ----------------------------------------------------------------------------
    def rebuild(self) -> None:
        """Redraw the lanes for the selected motion (on selection, training, trims)."""
        motion = self._model.selected_motion()
        self.shown_motion = motion.name if motion is not None else None
        for item in self._regions:
            self.plot.removeItem(item)
        self._regions = []
        self._show_trim()
        if motion is None:
            self.demo_curve.setData([], [])
            self.rollout_curve.setData([], [])
            self.end_line.hide()
            self.info_label.setText("Select a motion to see it here.")
            return
        demo_t, demo = self._demonstration(motion)
        roll_t, roll, note = self._rollout(motion)
        self.duration = float(motion.model.duration if motion.model is not None else motion.duration)
        t_end = self.duration * (CONTINUE_FACTOR if roll is not None else 1.0)
        self.plot.setXRange(0.0, max(t_end, 1e-3), padding=0.0)
        self.end_line.setPos(self.duration)
        self.end_line.show()
        self._set_lanes(self._lane_joints(demo, roll, motion))
        self._lanes(demo_t, demo, roll_t, roll)
        if motion.model is not None:
            self._shade(motion.model, t_end)
        hidden = len(self.joint_names) - len(self.lane_names)
        if hidden:
            note += f" {hidden} still joint{'s' if hidden > 1 else ''} not drawn (<i>still joints</i> shows them)."
        self.info_label.setText(note)
        self.info_label.setToolTip(note)
        self._fit_info()
        self.redraws += 1

    def _demonstration(self, motion) -> tuple[np.ndarray, np.ndarray | None]:
        traj = motion.trajectories.get("robot")
        if traj is None or traj.n_frames < 2:
            return np.empty(0), None
        names = list(traj.joints)
        angles = np.where(traj.valid, traj.angles, np.nan)
        cols = np.full((traj.n_frames, len(self.joint_names)), np.nan)
        for k, name in enumerate(self.joint_names):
            if name in names:
                cols[:, k] = angles[:, names.index(name)]
        return traj.times - traj.times[0], cols

    def _rollout(self, motion) -> tuple[np.ndarray, np.ndarray | None, str]:
        if motion.model is None:
            return np.empty(0), None, f"{motion.name}: not trained yet (the demonstration is shown)"
        from core.upg.rollout import rollout_motion
        from core.upg.trims import apply_trims

        model = motion.model
        try:
            trimmed = apply_trims(model, motion.trims)
        except ValueError as exc:
            return np.empty(0), None, f"{motion.name}: {exc}"
        t = np.arange(0.0, CONTINUE_FACTOR * model.duration, 1.0 / SAMPLE_HZ)
        if model.has_loop and model.loop_end is None:
            # an open loop is held at the motion's end: past it, draw what Hold plays (the loop's
            # steady posture and swing, core.upg.held), not the end's goals waving on
            from core.upg.held import held_output

            speeds = dict(zip(self._model.profile.joint_names, self._model.profile.max_speed_dps.tolist()))
            out = held_output(trimmed, t, speeds)
        else:
            out = rollout_motion(trimmed, t)
        cols = np.full((t.size, len(self.joint_names)), np.nan)
        names = list(trimmed.joint_names)
        for k, name in enumerate(self.joint_names):
            if name in names:
                cols[:, k] = out[:, names.index(name)]
        hold = "; Hold keeps it" if model.has_loop else ""
        return t, cols, (f"<b>{motion.name}</b>: {model.duration:.1f} s; {describe_sections(model)}{hold}. Grey: "
                         f"the demonstration, blue: the rollout (on past the dashed line). Click to play from there.")

    def _lane_joints(self, demo, roll, motion) -> list[str]:
        """The joints to draw: all with *still joints*, else those that move or carry a trim."""
        if self.still_box.isChecked():
            return list(self.joint_names)
        out = []
        for k, name in enumerate(self.joint_names):
            parts = [c[:, k] for c in (demo, roll) if c is not None]
            moves = any(np.isfinite(p).any() and np.nanmax(p) - np.nanmin(p) >= STILL_RANGE_DEG for p in parts)
            if moves or name in motion.trims:
                out.append(name)
        return out or list(self.joint_names)

    def _set_lanes(self, names: list[str]) -> None:
        """One lane per name, top to bottom; the axis labels them, in a smaller font when many."""
        self.lane_names = list(names)
        n = len(names)
        self.plot.setYRange(0.0, n, padding=0.0)
        self.plot.getAxis("left").setTicks([[(n - k - 0.5, name) for k, name in enumerate(names)], []])
        self._lane_font()

    def _lane_font(self) -> None:
        """The panel's font for the joint labels when each lane has room for it, else a smaller one."""
        n = max(len(self.lane_names), 1)
        per_lane = self.plot.height() / n if self.plot.height() > 0 else float("inf")
        roomy = n <= FULL_FONT_LANES and per_lane >= self.fontMetrics().height() + 2
        font = self.font() if roomy else self._small_font
        if font != getattr(self, "_lane_font_used", None):
            self._lane_font_used = font
            self.plot.getAxis("left").setStyle(tickFont=font, tickTextOffset=2)

    def _lanes(self, demo_t, demo, roll_t, roll) -> None:
        n = len(self.lane_names)
        xs_d, ys_d, xs_r, ys_r = [], [], [], []
        gap = np.array([np.nan])
        for row, name in enumerate(self.lane_names):
            k = self.joint_names.index(name)
            parts = [c[:, k] for c in (demo, roll) if c is not None]
            finite = np.concatenate([p[np.isfinite(p)] for p in parts]) if parts else np.empty(0)
            if finite.size == 0:
                continue
            lo, hi = float(finite.min()), float(finite.max())
            mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 5.0)
            base = n - row - 0.5

            def lane(y):
                return base + 0.42 * (y - mid) / half

            if demo is not None and np.isfinite(demo[:, k]).any():
                xs_d += [demo_t, gap]
                ys_d += [lane(demo[:, k]), gap]
            if roll is not None and np.isfinite(roll[:, k]).any():   # a muted joint has no rollout
                xs_r += [roll_t, gap]
                ys_r += [lane(roll[:, k]), gap]
        for curve, xs, ys in ((self.demo_curve, xs_d, ys_d), (self.rollout_curve, xs_r, ys_r)):
            if xs:
                curve.setData(np.concatenate(xs), np.concatenate(ys), connect="finite")
            else:
                curve.setData([], [])

    def _shade(self, model, t_end: float) -> None:
        for sec in model.sections:
            r, g, b, a = _SECTION_BRUSHES.get(sec.name, (128, 128, 128, 30))
            region = pg.LinearRegionItem((sec.start, sec.end), movable=False, brush=pg.mkBrush(r, g, b, a),
                                         pen=pg.mkPen(None))
            region.setZValue(-10)
            label = pg.TextItem(sec.name, color=(r, g, b), anchor=(0, 0))
            label.setPos(sec.start, len(self.lane_names))
            for item in (region, label):
                self.plot.addItem(item)
                self._regions.append(item)
        if t_end > model.duration:
            region = pg.LinearRegionItem((model.duration, t_end), movable=False, brush=pg.mkBrush(0, 0, 0, 18),
                                         pen=pg.mkPen(None))
            region.setZValue(-10)
            label = pg.TextItem("continues", color=(90, 90, 90), anchor=(0, 0))
            label.setPos(model.duration, len(self.lane_names))
            for item in (region, label):
                self.plot.addItem(item)
                self._regions.append(item)

    # --- playhead (frame timer) -------------------------------------------------------------
    def refresh(self, frame: int = 0) -> None:
        # 15 moves a second: each move redraws every trace the line crosses (18 joints over the
        # whole motion), a sixth of the window's idle CPU at 30 a second.
        if not self.isVisible() or frame % PLAYHEAD_EVERY:
            return
        engine = self._model.engine
        st = engine.state if engine is not None else None
        if st is not None and st.mode == "play" and st.motion == self.shown_motion and st.motion_time is not None:
            t = float(st.motion_time)
            if self.duration > 0 and t > CONTINUE_FACTOR * self.duration:
                t = t % self.duration
            if self.playhead.value() != t:
                self.playhead.setPos(t)
            if not self.playhead.isVisible():
                self.playhead.show()
        elif self.playhead.isVisible():
            self.playhead.hide()

    # --- seek -----------------------------------------------------------------------------------
    def _clicked(self, event) -> None:
        if event.button() != Qt.LeftButton or self.shown_motion is None:
            return
        vb = self.plot.getPlotItem().vb
        if not vb.sceneBoundingRect().contains(event.scenePos()):
            return
        t = float(vb.mapSceneToView(event.scenePos()).x())
        self.seek(t)

    def seek(self, t: float) -> None:
        """Play the selected motion from motion time ``t`` (clamped into its duration)."""
        if self.duration > 0:
            self._model.seek(min(max(t, 0.0), self.duration))

    # --- trims ------------------------------------------------------------------------------------
    def _current_trim(self) -> JointTrim:
        motion = self._model.selected_motion()
        if motion is None:
            return JointTrim()
        return motion.trims.get(self.trim_joint.currentText(), JointTrim())

    def _show_trim(self) -> None:
        trim = self._current_trim()
        self._editing = True
        self.offset_spin.setValue(trim.offset_deg)
        self.gain_spin.setValue(trim.gain)
        self.mute_box.setChecked(trim.mute)
        self._editing = False
        enabled = self._model.selected_motion() is not None
        for w in (self.offset_spin, self.gain_spin, self.mute_box, self.reset_trims_button):
            w.setEnabled(enabled)

    def _trim_edited(self, *_) -> None:
        if self._editing:
            return
        trim = JointTrim(float(self.offset_spin.value()), float(self.gain_spin.value()), self.mute_box.isChecked())
        self._model.set_trim(self.trim_joint.currentText(), trim)

    def _reset_trims(self) -> None:
        self._model.clear_trims()
