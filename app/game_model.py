"""The Game panel's state: the gesture vocabulary of the open library, the spotter, and the running mode.

A game thread (not the GUI's) takes each new frame of the live feed
(``feed.latest()``, deduplicated by frame time), feeds the running mode and
posts what it produced to the GUI thread as signals. Training the spotter
(about a second) runs on its own worker thread; the GUI never waits for it.

Modes: ``off``; ``command`` (:class:`core.game.modes.CommandMode` on the
app's engine, so every play passes the safety layer and is refused while the
e-stop is latched); ``copy`` (the robot plays a motion, the player imitates,
:class:`core.game.modes.LiveCopyScorer` scores); ``free`` (the app's mirror
with its clutch; a lost player returns the robot to rest, the engine's watchdog).
High scores are kept in QSettings (``game/high_scores``, JSON).
"""

from __future__ import annotations

import json
import threading
import time

from PySide6.QtCore import QObject, QSettings, Signal

from core.game.copy_me import CopyError, CopyRound, add_high_score, motion_reference
from core.game.modes import CommandMode, LiveCopyScorer
from core.game.recogniser import NULL_CLASS
from core.game.spotter import GestureSpotter, train_spotter_recogniser
from core.game.vocabulary import STOP_RESPONSE

MODES = ("off", "command", "copy", "free")
#: Frames a teaching take needs before it is kept.
MIN_TAKE_FRAMES = 10


class GameModel(QObject):
    """Parameters: the :class:`app.model.AppModel` and the QSettings that keep the high scores."""

    modeChanged = Signal(str)
    vocabularyChanged = Signal()
    trainingChanged = Signal(str)          # "training", "ready", "untrained: why"
    scoresChanged = Signal(object)         # dict class -> score (the spotter's live class scores)
    eventSpotted = Signal(object)          # CommandOutcome (command mode) or GestureEvent
    copyScore = Signal(object)             # CopyScore, live and final
    roundChanged = Signal(object)          # CopyRound
    teachingChanged = Signal(str, int)     # gesture name ("" when not recording), frames so far

    def __init__(self, app_model, settings: QSettings | None = None, parent=None):
        super().__init__(parent)
        self.app = app_model
        self.settings = settings if settings is not None else QSettings()
        self.mode = "off"
        self.spotter: GestureSpotter | None = None
        self.command: CommandMode | None = None
        self.copy: LiveCopyScorer | None = None
        self.round: CopyRound | None = None
        self._copy_deadline = 0.0
        self._player = "player"
        self.status = "untrained"
        self._teach: tuple[str, list] | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._last_time: float | None = None
        self._thread = threading.Thread(target=self._run, name="game", daemon=True)
        self._thread.start()
        app_model.safetyChanged.connect(self._safety_changed)

    # --- vocabulary -------------------------------------------------------------------------
    @property
    def vocabulary(self):
        return self.app.library.gestures

    def _changed(self) -> None:
        self.app.library.mark_dirty()
        self.app.libraryChanged.emit()
        self.vocabularyChanged.emit()

    def set_binding(self, gesture: str, response: str | None) -> None:
        """Bind a gesture to a motion name, :data:`STOP_RESPONSE` or None (Command table edit)."""
        self.vocabulary.get(gesture).response = response
        if self.command is not None:
            self.command.bindings[gesture] = response
        self._changed()

    def start_take(self, gesture: str) -> None:
        """Start recording a teaching take of ``gesture`` (a new name creates the gesture at the end)."""
        from core.game.vocabulary import gesture_name_problem

        problem = gesture_name_problem(gesture)
        if problem and gesture != NULL_CLASS:
            raise ValueError(f"gesture name {problem}")
        with self._lock:
            self._teach = (gesture, [])
        self.teachingChanged.emit(gesture, 0)

    def stop_take(self) -> int:
        """End the take, store it, retrain; return the gesture's number of takes (0: too short, dropped)."""
        with self._lock:
            teach, self._teach = self._teach, None
        self.teachingChanged.emit("", 0)
        if teach is None or len(teach[1]) < MIN_TAKE_FRAMES:
            return 0
        from core.skeleton import clip_from_frames

        name, frames = teach
        clip = clip_from_frames(frames, source=f"taught in the app: {name}")
        if name == NULL_CLASS:
            self.vocabulary.null_takes.append(clip)
            count = len(self.vocabulary.null_takes)
        else:
            count = self.vocabulary.add_take(name, clip)
        self._changed()
        self.train()
        return count

    def teach_demo_vocabulary(self) -> None:
        """Replace the vocabulary by the demo performer's (keeps the bindings of gestures it also has)."""
        from core.game.demo_gestures import teaching_vocabulary

        old = self.vocabulary.bindings()
        vocab = teaching_vocabulary()
        for c in vocab.classes:
            c.response = old.get(c.name)
        self.app.library.gestures = vocab
        self._changed()
        self.train()

    # --- training (worker thread) ------------------------------------------------------------
    def train(self) -> None:
        """Refit the spotter from the vocabulary off the GUI thread; ``trainingChanged`` says when."""
        vocab = self.vocabulary
        takes, sym = vocab.training_takes(), vocab.symmetric_names()
        if len({n for n, _ in takes if n != NULL_CLASS}) < 1 or not vocab.null_takes:
            self._set_status("untrained: teach at least one gesture and one idle/random take")
            return
        self._set_status("training")

        def work():
            try:
                recogniser, lengths = train_spotter_recogniser(takes, sym)
            except Exception as exc:  # noqa: BLE001 - shown in the panel, logged
                self.app.post(lambda: (self._set_status(f"untrained: {exc}"),
                                       self.app.report_error(f"gesture training: {exc}")))
                return
            self.app.post(lambda: self._trained(GestureSpotter(recogniser, lengths)))

        threading.Thread(target=work, name="game-training", daemon=True).start()

    def _trained(self, spotter: GestureSpotter) -> None:
        with self._lock:
            self.spotter = spotter
            if self.command is not None:
                self.command.spotter = spotter
        self._set_status("ready")

    def _set_status(self, text: str) -> None:
        self.status = text
        self.trainingChanged.emit(text)

    # --- modes --------------------------------------------------------------------------------
    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        with self._lock:
            self.command = None
            self.copy = None
        if self.mode == "free" and mode != "free":
            self.app.stop()
        if mode == "command":
            engine = self.app.host.engine
            if self.spotter is None or engine is None:
                self.app.report_error("command mode needs a trained vocabulary and a running engine")
                mode = "off"
            else:
                with self._lock:
                    self.spotter.reset()
                    self.command = CommandMode(self.spotter, engine, self.app.library.get, self.vocabulary.bindings())
        elif mode == "free":
            self.app.mirror()
        self.mode = mode
        self.modeChanged.emit(mode)

    def start_round(self, motions: list[str], player: str = "player") -> None:
        """Copy me: a round of ``motions``; the robot plays the first at once (refused while the stop is latched)."""
        if self.app.estop_latched:
            self.app.report_error("copy me: the emergency stop is latched (re-arm first)")
            self.modeChanged.emit(self.mode)
            return
        self.round = CopyRound(list(motions))
        self._player = player
        self.mode = "copy"
        self.modeChanged.emit("copy")
        self.roundChanged.emit(self.round)
        self._next_copy()

    def _next_copy(self) -> None:
        rnd = self.round
        engine = self.app.host.engine
        if rnd is None or rnd.done or engine is None:
            return
        motion = self.app.library.get(rnd.current)
        try:
            reference = motion_reference(motion, self.app.profile)
        except CopyError as exc:
            self.app.report_error(str(exc))
            return
        if motion.model is not None:
            try:
                model = motion.played_model()
            except ValueError as exc:
                self.app.report_error(f"copy me: {motion.name}: {exc}")
                return
            self.app._watch(engine.play(model, loop=False, name=motion.name), "copy me: play")
        with self._lock:
            self.copy = LiveCopyScorer(reference, self.app.profile)
            self._copy_deadline = time.monotonic() + float(reference.times[-1] - reference.times[0]) + 1.0

    def _safety_changed(self) -> None:
        if self.app.estop_latched and self.mode == "copy":
            self._void_round()

    def _void_round(self) -> None:
        """The stop ended the robot's demonstration: the round ends, nothing is scored or kept."""
        with self._lock:
            self.copy = None
        self.round = None
        self.mode = "off"
        self.modeChanged.emit("off")
        self._set_status("copy me: round stopped by the emergency stop (not scored)")

    def _end_round(self) -> None:
        self.mode = "off"
        self.modeChanged.emit("off")

    def _finish_copy(self) -> None:
        if self.app.estop_latched:     # the deadline came before the latch's signal did
            self._void_round()
            return
        with self._lock:
            scorer, self.copy = self.copy, None
        rnd = self.round
        if scorer is None or rnd is None:
            return
        try:
            score = scorer.final()
        except CopyError as exc:
            self.app.report_error(f"copy me: {exc}")
            return
        rnd.add(score)
        if rnd.done:
            # Saved before roundChanged: the panel redraws the high scores from the settings on it.
            self._keep_high_score(rnd)
        self.copyScore.emit(score)
        self.roundChanged.emit(rnd)
        if rnd.done:
            self._end_round()
        else:
            self._next_copy()

    def _keep_high_score(self, rnd: CopyRound) -> None:
        self.settings.setValue("game/high_scores", json.dumps(
            add_high_score(self.high_scores(), self._player, rnd.total, len(rnd.motions))))

    def high_scores(self) -> list[dict]:
        raw = self.settings.value("game/high_scores", "[]")
        try:
            table = json.loads(raw) if isinstance(raw, str) else []
        except ValueError:
            table = []
        return table if isinstance(table, list) else []

    # --- game thread ---------------------------------------------------------------------------
    def push_frame(self, frame) -> None:
        """Feed one frame to whatever runs (the game thread calls this; tests may too)."""
        with self._lock:
            teach, spotter, command, copy = self._teach, self.spotter, self.command, self.copy
        if teach is not None:
            teach[1].append(frame)
            if len(teach[1]) % 10 == 0:
                self.app.post(lambda n=len(teach[1]), g=teach[0]: self.teachingChanged.emit(g, n))
            return
        if command is not None:
            for outcome in command.push(frame):
                self.app.post(lambda o=outcome: self.eventSpotted.emit(o))
            self.app.post(lambda s=dict(command.spotter.scores): self.scoresChanged.emit(s))
        elif spotter is not None and self.mode == "off":
            for event in spotter.push(frame):
                self.app.post(lambda e=event: self.eventSpotted.emit(e))
            self.app.post(lambda s=dict(spotter.scores): self.scoresChanged.emit(s))
        if copy is not None:
            live = copy.push(frame)
            if live is not None:
                self.app.post(lambda s=live: self.copyScore.emit(s))
            if time.monotonic() > self._copy_deadline:
                self.app.post(self._finish_copy)

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            sample = self.app.feed.latest()
            if sample is None or sample.frame.time == self._last_time:
                continue
            self._last_time = sample.frame.time
            try:
                self.push_frame(sample.frame)
            except Exception as exc:  # noqa: BLE001 - one bad frame must not end the game
                self.app.post(lambda e=exc: self.app.report_error(f"game: {e}"))

    def shutdown(self) -> None:
        self._stop.set()
        self._thread.join(1.0)


__all__ = ["GameModel", "MODES", "STOP_RESPONSE"]
