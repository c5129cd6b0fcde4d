"""The workers part of the app model: recording takes, training, comparisons, imports.

All long work runs in :class:`app.workers.Worker` threads; their errors go to
the model's one error handler and their progress to ``trainingProgress``.
"""

from __future__ import annotations

from typing import Any, Callable

from app.training import TrainResult, robot_trajectory, settings_to_dict
from app.training_process import run_job
from app.workers import Worker
from core.io.library import Motion


class TrainingMixin:
    """Mixed into :class:`app.model.AppModel`."""

    def __init__(self) -> None:
        self.workers: list[Worker] = []
        self._ending: list[Worker] = []
        self.training: Worker | None = None
        self.last_result: TrainResult | None = None

    # --- generic workers ------------------------------------------------------------
    def run_worker(self, fn: Callable[[Callable[[Any], bool]], Any], name: str,
                   on_finished: Callable[[Any], None] | None = None,
                   on_progress: Callable[[Any], None] | None = None) -> Worker:
        worker = Worker(fn, name=name)
        worker.errored.connect(lambda m, d: self.post(lambda: self.report_error(m, d)))
        if on_finished is not None:
            worker.finished.connect(lambda result: self.post(lambda: on_finished(result)))
        if on_progress is not None:
            worker.progressed.connect(on_progress)
        worker.cancelled.connect(lambda: self.post(lambda: self.statusMessage.emit(f"{name}: cancelled")))
        for sig in (worker.finished, worker.errored, worker.cancelled):
            # Lambdas run in the emitting (worker) thread: hop to the GUI thread first.
            sig.connect(lambda *_: self.post(lambda: self._forget(worker)))
        self.workers.append(worker)
        worker.start()
        return worker

    def _forget(self, worker: Worker) -> None:
        if worker in self.workers:
            self.workers.remove(worker)
            # Keep the object until its QThread has really ended (destroying a running QThread aborts).
            self._ending = [w for w in self._ending if w.is_running()] + [worker]
        if worker is self.training:
            self.training = None
            self.trainingEnded.emit()

    # --- recording --------------------------------------------------------------------
    def start_recording(self) -> None:
        self.feed.start_recording()
        self.recordingChanged.emit(True)
        self.statusMessage.emit(f"recording from {self.feed.label}")

    def stop_recording(self) -> None:
        """End the take; its angles are computed in a worker, then it joins the library."""
        clip = self.feed.stop_recording()
        self.recordingChanged.emit(False)
        if clip is None:
            self.report_error("record: the take has fewer than 2 frames (is the source running?)")
            return
        taken = set(self.library.names())
        k = 1
        while f"take {k}" in taken:
            k += 1
        name, profile = f"take {k}", self.profile

        def job(progress):
            from core.capture.pipeline import clip_to_angles

            human = clip_to_angles(clip)
            motion = Motion(name=name, recording=clip, robot_profile=profile.name, tags=["recorded"])
            motion.trajectories["human"] = human
            motion.trajectories["robot"] = profile.retarget(human)
            return motion

        self.run_worker(job, f"record {name}", self.add_motion)

    # --- training -----------------------------------------------------------------------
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
        motion = self.selected_motion()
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
            return run_job("train", dict(trajectory=traj, optimizer=optimizer, settings=settings, seed=seed,
                                         profile_name=profile.name), progress, is_cancelled=self._training_cancelled)

        def finished(result: TrainResult):
            self.last_result = result
            if name in self.library:
                m = self.library.get(name)
                m.model = result.motion
                m.optimiser, m.seed = result.optimizer, seed
                m.optimiser_settings = settings_to_dict(settings)
                m.metrics = {k: v for k, v in result.metrics.items() if v is not None}
                if "robot" not in m.trajectories:
                    m.trajectories["robot"] = robot_trajectory(m, profile)
                m.touch()
                self.library.mark_dirty()
                self.libraryChanged.emit()
            self.trainingFinished.emit(result)
            self.statusMessage.emit(f"trained {name!r} with {optimizer} in {result.seconds:.1f} s")

        self.training = self.run_worker(job, f"train {name} ({optimizer})", finished, self._progress_relay)
        self.trainingStarted.emit(optimizer)
        return self.training

    def compare(self, methods: dict[str, Any], seed: int = 0) -> Worker | None:
        """Train every method on the selected motion and emit one ``comparisonRow`` each."""
        motion = self.selected_motion()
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
            return run_job("compare", dict(trajectory=traj, methods=methods, seed=seed), progress,
                           on_row=lambda row: self.post(lambda: self.comparisonRow.emit(row)),
                           is_cancelled=self._training_cancelled)

        self.training = self.run_worker(job, f"compare on {motion.name}", None, self._progress_relay)
        self.trainingStarted.emit("comparison: " + ", ".join(methods))
        return self.training

    def cancel_training(self) -> None:
        if self.training is not None:
            self.training.cancel()

    def wait_training(self, ms: int = 5000) -> None:
        for w in list(self.workers) + list(self._ending):
            w.wait(ms)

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
        was_clean = not self.library.dirty and len(self.library) == 0

        def job(progress):
            return run_job("demo", dict(profile=profile, settings=settings, seconds=seconds), progress,
                           is_cancelled=self._training_cancelled)

        def finished(out):
            motion, result = out
            self.last_result = result
            name = self.add_motion(motion)
            if was_clean:
                self.library.dirty = False
                self.libraryChanged.emit()
            self.trainingFinished.emit(result)
            if play:
                self._play(self.library.get(name), loop=True)

        self.training = self.run_worker(job, "demo motion", finished, self._progress_relay)
        self.trainingStarted.emit("fast (built-in demo motion)")
        return self.training
