"""``python -m app --bench``: how light, how smooth and how fast to train from the control room is
(a benchmark, not a test; the figures depend on the machine and its load).

Three phases, on the product's own path (the window, model, engine, preview and
servo emulator that ``python -m app`` starts, with their settings), after the
built-in demo motion is trained and looping:

1. **idle**: the demo feed, the engine at 100 Hz on the preview and the
   emulated servos, the preview and the plots running, nothing else asked:
   the app process's CPU time (all its threads) per wall second, in % of one core.
2. **under load**: one busy core started by the bench itself (a child process
   spinning at normal priority) beside the app: the GUI thread's lateness
   with a 5 ms probe timer (the longest stall, the 99th percentile) and the
   joint-angle plot redraws per second.
3. **fast train**: ``fast_jobs`` fast-learner jobs on the demo motion, each
   timed from the call a click on *Train* makes to the library holding the new
   model (the warm training process, its progress and result, the worker
   thread, the GUI thread's handling): the median, every job counted.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
from PySide6.QtCore import QObject, Qt, QTimer
from PySide6.QtWidgets import QApplication

#: Lateness probe period (ms): a stall shows up as a late tick.
PROBE_MS = 5
#: The keys of ``--bench --json`` (issue 16), in this order.
JSON_KEYS = ("idle_cpu_pct", "stall_max_ms", "stall_p99_ms", "redraw_per_s", "fast_train_ms_median")
TARGETS = {"idle_cpu_pct": 30.0, "stall_max_ms": 100.0, "stall_p99_ms": 50.0, "redraw_per_s": 30.0,
           "fast_train_ms_median": 300.0}


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process, all threads."""
    t = os.times()
    return t.user + t.system


class GuiBench(QObject):
    """Runs the three phases while ``window`` runs; quits the application at the end."""

    def __init__(self, window, seconds: float = 15.0, warmup_s: float = 3.0, fast_jobs: int = 9):
        super().__init__(window)
        self.window = window
        self.seconds = float(seconds)
        self.warmup_s = float(warmup_s)
        self.fast_jobs = int(fast_jobs)
        self.late_ms: list[float] = []
        self.fast_ms: list[float] = []
        self.results: dict[str, float] = {}
        self.notes: list[str] = []
        self._probe = QTimer(self)
        self._probe.setTimerType(Qt.PreciseTimer)
        self._probe.timeout.connect(self._tick)
        self._last = 0.0
        self._t0 = 0.0
        self._busy: subprocess.Popen | None = None

    # --- phases -------------------------------------------------------------------------
    def start(self) -> None:
        self._t0 = time.perf_counter()
        QTimer.singleShot(int(self.warmup_s * 1000), self._wait_ready)

    def _wait_ready(self) -> None:
        model = self.window.model
        rearms = getattr(self, "_rearms", 0)
        if (model.estop_latched and model.host.port == "emulator" and not model.connecting
                and not model.is_training and model.selected_motion() is not None and rearms < 3):
            # Only on the emulator: an overloaded machine can trip the engine's watchdog at start-up.
            # The bench measures the demo playing, so it re-arms (at most 3 times) and says so.
            self._rearms = rearms + 1
            self.notes.append(f"the engine stopped itself before the bench began ({model.estop_reason}); "
                              "re-armed (emulated servos only)")
            model.rearm()
            QTimer.singleShot(1500, lambda: model.play_selected(loop=True))
            QTimer.singleShot(2500, self._wait_ready)
            return
        ready = (model.engine is not None and not model.connecting and not model.is_training
                 and model.selected_motion() is not None and model.engine.state.mode == "play")
        if not ready and time.perf_counter() - self._t0 < 240.0:
            QTimer.singleShot(200, self._wait_ready)
            return
        if not ready:
            self.notes.append(f"the demo motion was not playing after 240 s (engine "
                              f"{model.engine.state.mode if model.engine else 'none'}); measuring anyway")
        # Let the first seconds of playback (blend-in, first redraws) pass before measuring.
        QTimer.singleShot(2000, self._idle_begin)

    def _idle_begin(self) -> None:
        self._cpu0, self._wall0 = _cpu_s(), time.perf_counter()
        QTimer.singleShot(int(self.seconds * 1000), self._idle_end)

    def _idle_end(self) -> None:
        wall = time.perf_counter() - self._wall0
        self.results["idle_cpu_pct"] = 100.0 * (_cpu_s() - self._cpu0) / wall
        self.idle_s = wall
        # Each phase's figure as soon as it is known (a long run stopped early keeps what it measured).
        print(f"[bench] idle: app process CPU {self.results['idle_cpu_pct']:.1f} % of one core over {wall:.0f} s "
              f"(engine {self.window.model.engine.state.mode if self.window.model.engine else 'none'})", flush=True)
        self._load_begin()

    def _load_begin(self) -> None:
        # One busy core beside the app, at normal priority (the app's own).
        self._busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        QTimer.singleShot(1000, self._load_measure)

    def _load_measure(self) -> None:
        self._redraws0 = self.window.plots.redraws
        self._preview0 = self.window.preview.frames_shown
        self._t_load = time.perf_counter()
        self._last = time.perf_counter()
        self._probe.start(PROBE_MS)
        QTimer.singleShot(int(self.seconds * 1000), self._load_end)

    def _tick(self) -> None:
        now = time.perf_counter()
        self.late_ms.append((now - self._last) * 1000.0 - PROBE_MS)
        self._last = now

    def _load_end(self) -> None:
        self._probe.stop()
        elapsed = time.perf_counter() - self._t_load
        late = np.array(self.late_ms) if self.late_ms else np.zeros(1)
        self.results["stall_max_ms"] = float(late.max())
        self.results["stall_p99_ms"] = float(np.percentile(late, 99))
        self.results["redraw_per_s"] = (self.window.plots.redraws - self._redraws0) / elapsed
        self.stall_p50_ms = float(np.percentile(late, 50))
        self.preview_fps = (self.window.preview.frames_shown - self._preview0) / elapsed
        self.load_s = elapsed
        print(f"[bench] one busy core: stall max {self.results['stall_max_ms']:.1f} ms, p99 "
              f"{self.results['stall_p99_ms']:.1f} ms, redraws {self.results['redraw_per_s']:.1f} /s", flush=True)
        self._stop_busy()
        self._fast_next()

    def _fast_next(self) -> None:
        model = self.window.model
        if len(self.fast_ms) >= self.fast_jobs or model.selected_motion() is None:
            self._finish()
            return
        from core.optim.base import default_settings

        name = model.selected
        t_click = time.perf_counter()

        def changed():
            motion = model.library.get(name) if name in model.library else None
            if motion is not None and motion.model is not None and motion.model is not before:
                model.libraryChanged.disconnect(changed)
                self.fast_ms.append((time.perf_counter() - t_click) * 1000.0)
                print(f"[bench] fast job {len(self.fast_ms)}: {self.fast_ms[-1]:.0f} ms", flush=True)
                QTimer.singleShot(100, self._fast_next)

        before = model.library.get(name).model
        model.libraryChanged.connect(changed)
        job = len(self.fast_ms)

        def give_up():
            if len(self.fast_ms) == job:     # this job never reached the library (failed): stop here
                model.libraryChanged.disconnect(changed)
                self.notes.append(f"fast job {job + 1} did not reach the library within 120 s")
                self._finish()

        if model.train("fast", default_settings("fast")) is None:
            model.libraryChanged.disconnect(changed)
            self.notes.append("fast training could not start")
            self._finish()
            return
        QTimer.singleShot(120000, give_up)

    def _finish(self) -> None:
        self.results["fast_train_ms_median"] = float(np.median(self.fast_ms)) if self.fast_ms else float("nan")
        model = self.window.model
        self.mode = model.engine.state.mode if model.engine is not None else "no engine"
        self.port = model.host.port
        # The fast jobs replaced the demo motion's model: the library is "unsaved", and quitting
        # would wait on the discard prompt forever with nobody to answer it. The bench's own
        # changes are not the user's: shut down first (no prompt), then quit.
        self.window.shutdown()
        QApplication.instance().quit()

    def _stop_busy(self) -> None:
        if self._busy is not None and self._busy.poll() is None:
            self._busy.kill()
            self._busy.wait(5)
        self._busy = None

    def close(self) -> None:
        self._stop_busy()

    # --- output ----------------------------------------------------------------------------
    def as_json(self) -> dict[str, float]:
        """Exactly the issue's keys."""
        return {k: round(float(self.results.get(k, float("nan"))), 2) for k in JSON_KEYS}

    def write_json(self, path: str) -> None:
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(self.as_json(), fh, indent=2)
            fh.write("\n")

    def report(self) -> str:
        r = self.results
        fast = ", ".join(f"{x:.0f}" for x in self.fast_ms)

        def mark(key, ok):
            return "ok" if ok else "MISSED"

        lines = [
            f"GUI bench (demo feed + engine 100 Hz + preview"
            f"{' + servos on ' + self.port if getattr(self, 'port', None) else ', no servos'}; engine mode "
            f"{getattr(self, 'mode', '?')}; load average {os.getloadavg()[0]:.1f} at the end):",
            f"  idle, {getattr(self, 'idle_s', 0):.0f} s: app process CPU {r.get('idle_cpu_pct', float('nan')):.1f} % "
            f"of one core  target <= {TARGETS['idle_cpu_pct']:.0f} %  "
            f"{mark('idle', r.get('idle_cpu_pct', 1e9) <= TARGETS['idle_cpu_pct'])}",
            f"  one busy core beside the app, {getattr(self, 'load_s', 0):.0f} s: longest GUI stall "
            f"{r.get('stall_max_ms', float('nan')):.1f} ms (target <= 100), p99 {r.get('stall_p99_ms', float('nan')):.1f} "
            f"ms (target <= 50), p50 {getattr(self, 'stall_p50_ms', float('nan')):.1f} ms; plot redraws "
            f"{r.get('redraw_per_s', float('nan')):.1f} /s (target >= 30); preview frames "
            f"{getattr(self, 'preview_fps', float('nan')):.1f} /s",
            f"  fast training, click to the model in the library: median "
            f"{r.get('fast_train_ms_median', float('nan')):.0f} ms over {len(self.fast_ms)} jobs ({fast})"
            f"  target <= 300 ms",
        ]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)
