"""``python -m app --bench``: the GUI thread's longest stall and the plot redraw rate,
with the demo running and a training run in the background (a benchmark, not a test)."""

from __future__ import annotations

import time

import numpy as np
from PySide6.QtCore import QObject, Qt, QTimer
from PySide6.QtWidgets import QApplication

#: Lateness probe period (ms): a stall shows up as a late tick.
PROBE_MS = 5


class GuiBench(QObject):
    """Measures while ``window`` runs; quits the application after ``seconds``."""

    def __init__(self, window, seconds: float = 15.0, warmup_s: float = 3.0):
        super().__init__(window)
        self.window = window
        self.seconds = float(seconds)
        self.warmup_s = float(warmup_s)
        self.late_ms: list[float] = []
        self._probe = QTimer(self)
        self._probe.setTimerType(Qt.PreciseTimer)
        self._probe.timeout.connect(self._tick)
        self._last = None
        self._t0 = 0.0
        self._frames0 = 0
        self._redraws0 = 0
        self._preview0 = 0
        self.training_started = ""

    def start(self) -> None:
        """Wait for the warm-up (and the built-in demo motion's training), then measure."""
        self._t0 = time.perf_counter()
        QTimer.singleShot(int(self.warmup_s * 1000), self._maybe_begin)

    def _maybe_begin(self) -> None:
        model = self.window.model
        ready = model.engine is not None and not model.connecting and not model.is_training
        if not ready and time.perf_counter() - self._t0 < 120.0:
            QTimer.singleShot(200, self._maybe_begin)
            return
        QTimer.singleShot(int(self.seconds * 1000), self._end)
        self._begin()

    def _begin(self) -> None:
        model = self.window.model
        # A background training run (a population learner with a real budget) while we measure.
        from core.optim.base import default_settings

        if model.selected_motion() is not None and not model.is_training:
            settings = default_settings("pso")
            settings.budget = 100000
            model.train("pso", settings)
            self.training_started = "pso"
        self._frames0 = self.window.frames
        self._redraws0 = self.window.plots.redraws
        self._preview0 = self.window.preview.frames_shown
        self._t_begin = time.perf_counter()
        self._last = time.perf_counter()
        self._probe.start(PROBE_MS)

    def _tick(self) -> None:
        now = time.perf_counter()
        self.late_ms.append((now - self._last) * 1000.0 - PROBE_MS)
        self._last = now

    def _end(self) -> None:
        self._probe.stop()
        self.mode = self.window.model.engine.state.mode if self.window.model.engine is not None else "no engine"
        self.port = self.window.model.host.port
        self._elapsed = time.perf_counter() - self._t_begin
        self.redraw_hz = (self.window.plots.redraws - self._redraws0) / self._elapsed
        self.preview_fps = (self.window.preview.frames_shown - self._preview0) / self._elapsed
        self.training_running = self.window.model.is_training
        self.window.model.cancel_training()
        QApplication.instance().quit()

    def report(self) -> str:
        late = np.array(self.late_ms) if self.late_ms else np.zeros(1)
        return (f"GUI bench over {self._elapsed:.1f} s (demo feed + engine 100 Hz + preview"
                f"{' + servos on ' + self.port if self.port else ', no servos'}"
                f"{', training ' + self.training_started + (' (running throughout)' if self.training_running else ' (finished early)') if self.training_started else ', no training'}; engine mode {self.mode}):\n"
                f"  longest GUI stall: {late.max():.1f} ms (probe every {PROBE_MS} ms; p99 lateness "
                f"{np.percentile(late, 99):.1f} ms, p50 {np.percentile(late, 50):.1f} ms)  target <= 50 ms\n"
                f"  plot redraw rate: {self.redraw_hz:.1f} /s  target >= 30 /s\n"
                f"  preview frames shown: {self.preview_fps:.1f} /s")
