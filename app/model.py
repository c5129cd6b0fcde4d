"""The one app model: every panel is built from it and reacts to its signals.

It owns the domain objects (robot profile, live feed, engine host, motion
library) and the safety latch shown by the e-stop bar; widgets own no domain
state. Threads other than the GUI's reach it only through :meth:`post` (a
queued signal), so its state changes on the GUI thread alone.
"""

from __future__ import annotations

import sys
from typing import Any, Callable

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.engine_host import EMULATOR_PORT, EngineHost
from app.errors import ErrorLog
from app.live_feed import LiveFeed
from app.model_library import LibraryMixin
from app.model_training import TrainingMixin
from app.telemetry import Telemetry
from core.capture import live_robot as _kernels  # noqa: F401 - loads the numba kernels before any engine runs
from core.robot import RobotProfile, load_profile


class AppModel(LibraryMixin, TrainingMixin, QObject):
    """State and commands of the control room.

    Signals
    -------
    safetyChanged()
        The e-stop latch or its reason changed.
    engineChanged()
        An engine was (re)built or the servo connection changed.
    libraryChanged()
        Motions were added, removed, renamed, trained, or another library opened.
    selectionChanged(str)
        The selected motion.
    recordingChanged(bool)
    sourceChanged(str)
        The live source label.
    trainingStarted(str), trainingProgress(object), trainingFinished(object), trainingEnded()
        A training or comparison run (progress info is ``core.optim.base.ProgressInfo``).
    comparisonRow(object)
        One :class:`app.training.ComparisonRow`.
    errorRaised(str, str)
        Message and detail, from any worker or command: the one error handler.
    statusMessage(str)
    """

    safetyChanged = Signal()
    engineChanged = Signal()
    libraryChanged = Signal()
    selectionChanged = Signal(str)
    recordingChanged = Signal(bool)
    sourceChanged = Signal(str)
    trainingStarted = Signal(str)
    trainingProgress = Signal(object)
    trainingFinished = Signal(object)
    trainingEnded = Signal()
    comparisonRow = Signal(object)
    errorRaised = Signal(str, str)
    statusMessage = Signal(str)
    _invoke = Signal(object)

    def __init__(self, profile: RobotProfile | str = "bioloid", preview: bool = True, parent=None):
        QObject.__init__(self, parent)
        # Short GIL switch interval from the start (the engine sets it too, but only once its
        # sinks are open): the in-process servo emulator must answer pings within milliseconds
        # while the GUI, the feed and training run Python.
        self._prev_switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0005)
        self._invoke.connect(lambda fn: fn())
        self.profile = profile if isinstance(profile, RobotProfile) else load_profile(profile)
        self.errors = ErrorLog()
        self.estop_latched = False
        self.estop_reason = ""
        self.port_wanted: str | None = None
        self.connecting = False
        self.feed = LiveFeed(self.profile, on_error=lambda m, d: self.post(lambda: self.report_error(m, d)))
        self.host = EngineHost(self.profile, preview=preview, listener=self._on_engine_event)
        self.host.estop_reason_on_start = lambda: self.estop_reason if self.estop_latched else None
        self.telemetry = Telemetry(len(self.profile.joints))
        self._pending_play = None
        LibraryMixin.__init__(self)
        TrainingMixin.__init__(self)

    # --- threads -> GUI ------------------------------------------------------------
    def post(self, fn: Callable[[], Any]) -> None:
        """Run ``fn`` on the GUI thread (callable from any thread)."""
        self._invoke.emit(fn)

    def report_error(self, message: str, detail: str = "") -> None:
        """The one place errors go: the log, then the status bar and error panel via the signal."""
        self.errors.add(message, detail)
        self.errorRaised.emit(message, detail)

    def _watch(self, future, what: str, on_done: Callable[[Any], None] | None = None) -> None:
        """Report a command future's exception (engine thread) on the GUI thread."""
        def done(f):
            exc = f.exception()
            if exc is not None:
                self.post(lambda: self.report_error(f"{what}: {exc}", repr(exc)))
            elif on_done is not None:
                result = f.result()
                self.post(lambda: on_done(result))
        future.add_done_callback(done)

    def _on_engine_event(self, state) -> None:
        # Engine thread: keep it cheap, hand over to the GUI thread.
        self.post(self.sync_safety)

    # --- startup / shutdown -------------------------------------------------------------
    def start_demo(self, port: str | None = EMULATOR_PORT, source: str = "demo",
                   then: Callable[[], None] | None = None) -> None:
        """Demo source, MuJoCo preview and (by default) the servo emulator; ``then`` runs once connected."""
        try:
            self.set_source(source)
        except Exception as exc:
            self.report_error(f"live source: {exc}")
        self.connect_servos(port, then)

    def shutdown(self, timeout: float = 10.0) -> None:
        """Stop the feed, training and engine (servos torque off). Called once, at exit."""
        self.feed.stop()
        self.cancel_training()
        fut = self.host.shutdown()
        try:
            fut.result(timeout)
        except Exception as exc:
            self.errors.add(f"shutdown: {exc}")
        self.feed.join(1.0)
        self.wait_training(2000)
        sys.setswitchinterval(self._prev_switch)

    # --- live source ------------------------------------------------------------------
    def set_source(self, kind: str, argument: str = "") -> None:
        self.feed.start(kind, argument)
        self.sourceChanged.emit(self.feed.label)

    # --- servos / engine ----------------------------------------------------------------
    @property
    def engine(self):
        return self.host.engine

    def connect_servos(self, port: str | None, then: Callable[[], None] | None = None) -> None:
        """Rebuild the engine with the servo sink on ``port`` (None: preview only); never blocks."""
        self.port_wanted = port
        self.connecting = True
        self.engineChanged.emit()

        def done(f):
            exc = f.exception()
            def finish():
                self.connecting = False
                if exc is not None:
                    self.report_error(f"servo port {port}: {exc}", repr(exc))
                self._latch_new_engine()
                self.sync_safety()
                self.engineChanged.emit()
                pending, self._pending_play = self._pending_play, None
                if pending is not None and self.host.engine is not None:
                    self._play(*pending)
                if then is not None:
                    then()
            self.post(finish)
        self.host.configure(port).add_done_callback(done)

    def disconnect_servos(self) -> None:
        self.connect_servos(None)

    # --- safety -------------------------------------------------------------------------
    def emergency_stop(self, reason: str = "operator") -> None:
        """Latch the stop at once, in the app and the engine (nothing waits)."""
        engine = self.host.engine
        if engine is not None:
            engine.emergency_stop(reason)
        if not self.estop_latched:
            self.estop_latched, self.estop_reason = True, reason
            self.statusMessage.emit(f"EMERGENCY STOP: {reason}")
            self.safetyChanged.emit()

    def _latch_new_engine(self) -> None:
        """A stop pressed while the engine was being rebuilt reaches the new engine too.

        The host starts a new engine latched when the app is (``estop_reason_on_start``),
        but a press after it asked and before the new engine was in place reached no
        engine at all; sending it again here is harmless (the first reason is kept).
        """
        engine = self.host.engine
        if engine is not None and self.estop_latched:
            engine.emergency_stop(self.estop_reason)

    def rearm(self) -> None:
        """Ask the engine to re-arm; the latch is released only once the engine agreed."""
        engine = self.host.engine
        if engine is None:
            if not self.connecting:
                self._release_latch()
            return

        def done(f):
            exc = f.exception()
            if exc is not None:
                self.post(lambda: self.report_error(f"re-arm refused: {exc}", repr(exc)))
            else:
                self.post(self._release_latch)
        engine.rearm().add_done_callback(done)

    def _release_latch(self) -> None:
        self.estop_latched, self.estop_reason = False, ""
        self.statusMessage.emit("re-armed: motion allowed")
        self.safetyChanged.emit()

    def sync_safety(self) -> None:
        """Take a latch the engine set on its own (a servo alarm, a write error)."""
        engine = self.host.engine
        if engine is None:
            return
        st = engine.state
        if st.estop_latched and not self.estop_latched:
            self.estop_latched, self.estop_reason = True, st.estop_reason or "engine"
            self.report_error(f"EMERGENCY STOP by the engine: {self.estop_reason}")
            self.safetyChanged.emit()

    # --- transport --------------------------------------------------------------------------
    def play_selected(self, loop: bool) -> None:
        motion = self.selected_motion()
        if motion is None or motion.model is None:
            self.report_error("play: select a trained motion first")
            return
        self._play(motion, loop)

    def _play(self, motion, loop: bool) -> None:
        engine = self.host.engine
        if engine is None:
            if self.connecting:  # the engine is being (re)built: play once it runs
                self._pending_play = (motion, loop)
                return
            self.report_error("play: the engine is not running (connect the preview or servos)")
            return
        self.playing_name = motion.name
        self._watch(engine.play(motion.model, loop=loop, name=motion.name), f"play {motion.name}")

    def blend_to_next(self) -> None:
        """Play the next trained motion after the one playing (smooth hand-over in the engine)."""
        trained = [m for m in self.library if m.model is not None]
        if not trained:
            self.report_error("blend: no trained motion in the library")
            return
        names = [m.name for m in trained]
        current = self.playing_name if self.playing_name in names else None
        nxt = trained[(names.index(current) + 1) % len(trained)] if current else trained[0]
        engine = self.host.engine
        loop = bool(engine.state.loop) if engine is not None else True
        self.select(nxt.name)
        self._play(nxt, loop)

    def stop(self) -> None:
        if self.host.engine is not None:
            self._watch(self.host.engine.stop(), "stop")

    def mirror(self) -> None:
        engine = self.host.engine
        if engine is None:
            return
        from core.playback.targets import LiveTargets

        live = LiveTargets(len(self.profile.joints))
        self.feed.live_targets = live
        self._watch(engine.mirror(live), "mirror")

    def set_modulation(self, what: str, value: float) -> None:
        """``what``: amplitude (factor), tempo (factor) or offset (degrees); acts live."""
        engine = self.host.engine
        if engine is None:
            return
        setter = {"amplitude": engine.set_amplitude, "tempo": engine.set_tempo, "offset": engine.set_offset}[what]
        self._watch(setter(float(value)), f"set {what}")

    # --- sampling (GUI timer) ---------------------------------------------------------------
    def sample(self) -> None:
        """Append one telemetry sample: demonstration, learned (desired) and commanded angles."""
        engine = self.host.engine
        st = engine.state if engine is not None else None
        demo = None
        if st is not None and st.mode == "play" and st.motion_time is not None:
            demo = self.demonstration_at(st.motion, st.motion_time)
        if demo is None:
            s = self.feed.latest()
            demo = s.robot_deg if s is not None else None
        n = len(self.profile.joints)
        nan = np.full(n, np.nan)
        self.telemetry.append(demo if demo is not None else nan,
                              st.desired_deg if st is not None else nan,
                              st.commanded_deg if st is not None else nan)
