"""The engine host's controller: the safety latch shown by the e-stop bar, the servo
connection, the transport (play, seek, hold, finish, stop, blend, mirror, live
modulation) and the telemetry the plots draw.

It owns the :class:`app.engine_host.EngineHost` (which builds the engine off
the GUI thread) and talks to the engine only through its queued commands,
whose errors go to the hub's one error handler.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.engine_host import EngineHost
from app.telemetry import Telemetry
from core.robot import RobotProfile

#: A play asked this recently may still be queued in the engine: Hold counts it as playing.
PLAY_START_S = 1.0


class EngineControl(QObject):
    """Parameters: the hub, the robot profile, the live feed (mirror, telemetry), the library
    document (what to play), and whether to run the MuJoCo preview.

    Signals
    -------
    safetyChanged()
        The e-stop latch or its reason changed.
    engineChanged()
        An engine was (re)built or the servo connection changed.
    """

    safetyChanged = Signal()
    engineChanged = Signal()

    def __init__(self, hub, profile: RobotProfile, feed, document, preview: bool = True,
                 parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._hub = hub
        self.report_error = hub.report_error
        self.statusMessage = hub.statusMessage
        self.post = hub.post
        self._watch = hub.watch
        self.profile = profile
        self.feed = feed
        self.document = document
        self.estop_latched = False
        self.estop_reason = ""
        self.port_wanted: str | None = None
        self.connecting = False
        self.playing_name: str | None = None
        self._play_asked_at = float("-inf")     # time.monotonic() of the last play or seek asked
        self.host = EngineHost(self.profile, preview=preview, listener=self._on_engine_event)
        self.host.estop_reason_on_start = lambda: self.estop_reason if self.estop_latched else None
        self.telemetry = Telemetry(len(self.profile.joints))
        self._pending_play = None
        document.motionRenamed.connect(self._motion_renamed)

    def _motion_renamed(self, old: str, new: str) -> None:
        # The engine's label, Hold, Blend, the playhead and the demonstration trace find it by name.
        if self.playing_name == old:
            self.playing_name = new
        engine = self.host.engine
        if engine is not None:
            self._watch(engine.rename_playing(old, new), "rename")

    def _on_engine_event(self, state) -> None:
        # Engine thread: keep it cheap, hand over to the GUI thread.
        self.post(self.sync_safety)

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
    def shutdown(self, timeout: float = 10.0) -> None:
        """Stop the engine (servos torque off), the emulator and the renderer; waits up to ``timeout``."""
        fut = self.host.shutdown()
        try:
            fut.result(timeout)
        except Exception as exc:
            self._hub.errors.add(f"shutdown: {exc}")

    def play_selected(self, loop: bool) -> None:
        motion = self.document.selected_motion()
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
        try:
            model = motion.played_model()
        except ValueError as exc:
            self.report_error(f"play {motion.name}: {exc}")
            return
        self.playing_name = motion.name
        self._play_asked_at = time.monotonic()
        self._watch(engine.play(model, loop=loop, name=motion.name), f"play {motion.name}")

    def seek(self, t: float) -> None:
        """Play the selected motion from motion time ``t`` (the timeline's click), looping as now.

        The player is built and advanced to ``t`` here (its exact step); the engine
        blends from the pose it commands now to the player's, as for any play.
        """
        motion = self.document.selected_motion()
        engine = self.host.engine
        if motion is None or motion.model is None:
            self.report_error("seek: select a trained motion first")
            return
        if engine is None:
            self.report_error("seek: the engine is not running (connect the preview or servos)")
            return
        from core.playback.engine import default_player_factory

        loop = bool(engine.state.loop) if engine.state.mode == "play" else True
        try:
            player = default_player_factory(motion.played_model(), self.profile, loop)
            player.step(max(0.0, float(t)))
        except Exception as exc:
            self.report_error(f"seek {motion.name}: {exc}", repr(exc))
            return
        self.playing_name = motion.name
        self._play_asked_at = time.monotonic()
        self._watch(engine.play(player, loop=loop, name=motion.name), f"seek {motion.name}")

    def hold_loop(self, on: bool) -> bool:
        """Sustain: hold the playing motion's loop (``on``) or let it play on to its end.

        Returns False (and says why in the status bar) when there is no loop to hold:
        nothing is playing, or the playing motion has no loop section (a reach, or a
        take too short for its waving to count as a rhythm): Hold would do nothing.
        """
        engine = self.host.engine
        if on:
            # the motion last asked to play (its play command may still be queued)
            playing = next((m for m in self.document.trained() if m.name == self.playing_name), None) \
                if engine is not None else None
            if playing is not None and engine.state.mode != "play" \
                    and time.monotonic() - self._play_asked_at > PLAY_START_S:
                playing = None    # it ended (Stop, Finish's outro, the stop): Hold pressed 1 s and said nothing
            if playing is None:
                self.statusMessage.emit("hold: nothing is playing (play a motion, then Hold keeps its loop)")
                return False
            if not playing.model.has_loop:
                self.statusMessage.emit(f"hold: {playing.name!r} has no loop section to sustain; it plays once")
                return False
        if engine is not None:
            self._watch(engine.hold_loop(bool(on)), "hold loop")
        return True

    def finish(self) -> None:
        """End the held loop at its phase, play the outro, then hold the final pose."""
        engine = self.host.engine
        if engine is not None:
            self._watch(engine.finish(), "finish")

    def blend_to_next(self) -> None:
        """Play the next trained motion after the one playing (smooth hand-over in the engine)."""
        trained = self.document.trained()
        if not trained:
            self.report_error("blend: no trained motion in the library")
            return
        names = [m.name for m in trained]
        current = self.playing_name if self.playing_name in names else None
        nxt = trained[(names.index(current) + 1) % len(trained)] if current else trained[0]
        engine = self.host.engine
        loop = bool(engine.state.loop) if engine is not None else True
        self.document.select(nxt.name)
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
        """``what``: amplitude (factor), tempo (factor) or offset (degrees: a scalar or one per joint); acts live."""
        engine = self.host.engine
        if engine is None:
            return
        setter = {"amplitude": engine.set_amplitude, "tempo": engine.set_tempo, "offset": engine.set_offset}[what]
        self._watch(setter(value if what == "offset" else float(value)), f"set {what}")

    # --- sampling (GUI timer) ---------------------------------------------------------------
    def sample(self) -> None:
        """Append one telemetry sample: demonstration, learned (desired) and commanded angles."""
        engine = self.host.engine
        st = engine.state if engine is not None else None
        demo = None
        if st is not None and st.mode == "play" and st.motion_time is not None:
            demo = self.document.demonstration_at(st.motion, st.motion_time, st.section)
        if demo is None:
            s = self.feed.latest()
            demo = s.robot_deg if s is not None else None
        n = len(self.profile.joints)
        nan = np.full(n, np.nan)
        self.telemetry.append(demo if demo is not None else nan,
                              st.desired_deg if st is not None else nan,
                              st.commanded_deg if st is not None else nan)
