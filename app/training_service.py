"""The training service: training, comparison and the built-in demo motion, each a job in the
warm training process (:class:`app.training_process.TrainingProcess`) driven by a worker thread.

It owns the running job and its outcome, emits the training signals the
Training and Optimiser panels draw from, and writes results into the library
document.
"""

from __future__ import annotations

from typing import Any, Callable

from PySide6.QtCore import QObject, Signal

from app.training import TrainResult, robot_trajectory, settings_to_dict
from app.training_process import TrainingProcess
from app.workers import Worker


class TrainingService(QObject):
    """Runs one training job at a time.

    Parameters
    ----------
    hub : app.hub.AppHub
    profile : RobotProfile
    document : app.library_document.LibraryDocument
        Where the trained motions go.
    play : callable ``(Motion, loop: bool)``
        Plays the built-in demo motion once it is trained.

    Signals
    -------
    trainingStarted(str), trainingProgress(object), trainingFinished(object), trainingEnded()
        A training or comparison run (progress info is ``core.optim.base.ProgressInfo``).
    comparisonRow(object)
        One :class:`app.training.ComparisonRow`.
    """

    trainingStarted = Signal(str)
    trainingProgress = Signal(object)
    trainingFinished = Signal(object)
    trainingEnded = Signal()
    comparisonRow = Signal(object)

    def __init__(self, hub, profile, document, play: Callable[[Any, bool], None],
                 parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._hub = hub
        self.profile = profile
        self.document = document
        self._play = play
        self.report_error = hub.report_error
        self.statusMessage = hub.statusMessage
        self.training: Worker | None = None
        self.training_settings: Any = None
        self.last_result: TrainResult | None = None
        self.training_outcome = ""   # how the last run ended: finished, cancelled, failed
        self.training_process = TrainingProcess()   # the warm child every job runs in

    # --- training -----------------------------------------------------------------------
    def _ended(self, worker: Worker) -> None:
        if worker is self.training:
            self.training = None
            self.training_outcome = worker.outcome
            self.trainingEnded.emit()

    def _run(self, fn, name: str, on_finished=None) -> Worker:
        return self._hub.run_worker(fn, name, on_finished, self._progress_relay, on_end=self._ended)

    @property
    def is_training(self) -> bool:
        return self.training is not None

    def _training_cancelled(self) -> bool:
        # Read from the worker thread: one attribute read, no lock needed.
        worker = self.training
        return worker is not None and worker.is_cancelled

    def _progress_relay(self, info) -> None:
        if info is not None:
            self.trainingProgress.emit(info)

    def train(self, optimizer: str, settings: Any = None, seed: int = 0) -> Worker | None:
        """Train the selected motion with ``optimizer`` (in a child process); the result replaces its model."""
        motion = self.document.selected_motion()
        if motion is None:
            self.report_error("train: select or record a motion first")
            return None
        if self.training is not None:
            self.report_error("train: a training run is already going (cancel it first)")
            return None
        from core.optim.base import default_settings

        settings = settings if settings is not None else default_settings(optimizer)
        self.training_settings = settings
        profile, name = self.profile, motion.name

        def job(progress):
            traj = robot_trajectory(motion, profile)
            return self.training_process.run("train", dict(trajectory=traj, optimizer=optimizer, settings=settings, seed=seed,
                                         profile_name=profile.name), progress, is_cancelled=self._training_cancelled)

        def finished(result: TrainResult):
            self.last_result = result
            # The motion object, not its name: it may have been renamed while it trained.
            lib = self.document.library
            if motion.name not in lib or lib.get(motion.name) is not motion:
                self.report_error(f"train: motion {name!r} was deleted while it trained; the "
                                  f"{optimizer} result was not stored")
                return
            self.document.store_result(motion.name, result, seed, settings_to_dict(settings), profile)
            self.trainingFinished.emit(result)
            self.statusMessage.emit(f"trained {motion.name!r} with {optimizer} in {result.seconds:.1f} s")

        self.training = self._run(job, f"train {name} ({optimizer})", finished)
        self.trainingStarted.emit(optimizer)
        return self.training

    def compare(self, methods: dict[str, Any], seed: int = 0) -> Worker | None:
        """Train every method on the selected motion and emit one ``comparisonRow`` each."""
        motion = self.document.selected_motion()
        if motion is None:
            self.report_error("compare: select or record a motion first")
            return None
        if self.training is not None:
            self.report_error("compare: a training run is already going (cancel it first)")
            return None
        profile = self.profile
        self.training_settings = None

        def job(progress):
            traj = robot_trajectory(motion, profile)
            return self.training_process.run("compare", dict(trajectory=traj, methods=methods, seed=seed), progress,
                           on_row=lambda row: self._hub.post(lambda: self.comparisonRow.emit(row)),
                           is_cancelled=self._training_cancelled)

        self.training = self._run(job, f"compare on {motion.name}")
        self.trainingStarted.emit("comparison: " + ", ".join(methods))
        return self.training

    def cancel_training(self) -> None:
        if self.training is not None:
            self.training.cancel()

    def wait_training(self, ms: int = 5000) -> None:
        self._hub.wait_workers(ms)

    # --- the built-in demo motion -----------------------------------------------------
    def seed_demo_motion(self, play: bool = True, seconds: float = 8.0) -> Worker:
        """Train the demo performer's drumming (fast learner, small settings) and loop it.

        The newcomer's first run: the training panel shows a real run, then the
        preview and the servos move. The library stays "clean" if it was empty.
        """
        from core.optim.base import default_settings

        settings = default_settings("fast")   # milliseconds: no smaller settings needed
        self.training_settings = settings
        profile = self.profile
        doc = self.document
        was_clean = not doc.library.dirty and len(doc.library) == 0

        def job(progress):
            return self.training_process.run("demo", dict(profile=profile, settings=settings, seconds=seconds), progress,
                           is_cancelled=self._training_cancelled)

        def finished(out):
            motion, result = out
            self.last_result = result
            name = doc.add_motion(motion)
            if was_clean:
                doc.library.dirty = False
                doc.libraryChanged.emit()
            self.trainingFinished.emit(result)
            if play:
                self._play(doc.library.get(name), True)

        self.training = self._run(job, "demo motion", finished)
        self.trainingStarted.emit("fast (built-in demo motion)")
        return self.training

    def shutdown(self, wait_ms: int = 2000) -> None:
        """Cancel a running job, wait for its worker, and stop the training process."""
        self.cancel_training()
        self.wait_training(wait_ms)
        self.training_process.shutdown()
