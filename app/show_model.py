"""The Show panel's state: the library's shows and soundtracks, and playing a show on the app's engine.

Its own object beside :class:`app.model.AppModel` (which it only reads:
library, engine host, error handler), so the show feature touches no shared
app code but one dock line. A show plays in a :class:`app.workers.Worker`
(a QThread) running :func:`core.sound.show_runner.run_show`; every command it
sends goes through the engine's safety layer, and the e-stop (bar, keyboard,
``core estop``) ends it like any playback.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from PySide6.QtCore import QObject, Signal

from core.errors import UPGError


class ShowModel(QObject):
    """Signals: ``showsChanged()``, ``itemStarted(int, str)``, ``showEnded(str)`` (why)."""

    showsChanged = Signal()
    itemStarted = Signal(int, str)
    showEnded = Signal(str)

    def __init__(self, app_model, parent: QObject | None = None):
        super().__init__(parent)
        self.app = app_model
        self.output_spec = "none"
        self._worker = None
        self._tmp: tempfile.TemporaryDirectory | None = None
        self.playing: str | None = None
        app_model.libraryChanged.connect(self.showsChanged.emit)

    @property
    def library(self):
        return self.app.library

    def show_names(self) -> list[str]:
        return list(self.library.shows)

    def describe(self, name: str) -> list[str]:
        """One line per item: motion, length, sound, speech (the timeline's rows)."""
        from core.sound.shows import Show, ShowItem

        show = self.library.shows.get(name) or Show(name, [ShowItem(name)] if name in self.library else [])
        rows = []
        for i, item in enumerate(show.items):
            m = self.library.get(item.motion) if item.motion in self.library else None
            snd = self.library.sounds.get(item.motion)
            dur = item.seconds if item.seconds is not None else max(
                getattr(m.model, "duration", 0.0) if m is not None and m.model is not None else 0.0,
                snd.info.duration if snd is not None else 0.0)
            text = f"{i + 1}. {item.motion}  {dur:.1f} s  " + (f"sound {snd.filename}" if snd else "no sound")
            text += "".join(f"  say {e.text!r} at {e.at:g} s" for e in item.say)
            rows.append(text)
        return rows

    # --- editing (GUI thread; the library is saved by the app's Save) ---------------------
    def set_sound(self, motion: str, path: str | Path | None) -> bool:
        """Give ``motion`` a soundtrack (checked first: a bad file changes nothing) or remove it."""
        from core.sound.soundtrack import Soundtrack

        try:
            sound = Soundtrack.from_file(path) if path else None
            self.library.set_sound(motion, sound)
        except UPGError as exc:
            self.app.report_error(f"soundtrack: {exc}")
            return False
        self.app.libraryChanged.emit()
        return True

    def define_show(self, name: str, motions: list[str]) -> bool:
        from core.sound.shows import Show, ShowItem

        missing = [m for m in motions if m not in self.library]
        if not name.strip() or not motions or missing:
            self.app.report_error(f"show: give a name and motions of the library (unknown: {missing})")
            return False
        self.library.shows[name] = Show(name, [ShowItem(m) for m in motions])
        self.library.mark_dirty()
        self.app.libraryChanged.emit()
        return True

    # --- playing ------------------------------------------------------------------------------
    def play(self, name: str) -> bool:
        """Start show (or motion) ``name`` on the app's engine; False (error reported) if it cannot."""
        from app.workers import Worker
        from core.sound.outputs import build_output
        from core.sound.show_runner import prepare_show, run_show
        from core.sound.shows import Show, ShowItem

        engine = self.app.host.engine
        if engine is None:
            self.app.report_error("show: the engine is not running (connect the preview or servos)")
            return False
        if self.app.estop_latched or engine.state.estop_latched:
            # refused like every other play (it used to start and end at once: "show ended")
            self.app.report_error("show: the emergency stop is latched (re-arm first)")
            return False
        if self.playing is not None:
            self.app.report_error("show: a show is playing; stop it first")
            return False
        if self._worker is not None:   # the last show has ended: its thread is finishing
            self._worker.wait(5000)
        show = self.library.shows.get(name) or (Show(name, [ShowItem(name)]) if name in self.library else None)
        if show is None:
            self.app.report_error(f"show: no show or motion {name!r}")
            return False
        try:
            output = build_output(self.output_spec)
            self._tmp = tempfile.TemporaryDirectory(prefix="upg-show-")
            items = prepare_show(self.library, show, Path(self._tmp.name))
        except UPGError as exc:
            self.app.report_error(f"show {name!r}: {exc}")
            return False

        def work(progress):
            try:
                for i, item_name in run_show(engine, items, output, cancelled=lambda: not progress(None),
                                             on_warning=lambda w: self.app.post(lambda: self.app.report_error(w))):
                    progress((i, item_name))
            finally:
                if output is not None:
                    output.close()
            # run_show returns quietly at a latch: the panel must say why the show ended
            return "stopped by the emergency stop" if engine.state.estop_latched else "ended"

        self._worker = Worker(work, name=f"show {name}", max_rate_hz=1000.0)
        self._worker.progressed.connect(lambda info: info and self.itemStarted.emit(*info))
        self._worker.finished.connect(lambda why: self._ended(why))
        self._worker.cancelled.connect(lambda: self._ended("stopped"))
        self._worker.errored.connect(lambda m, d: (self.app.report_error(m, d), self._ended("error")))
        self.playing = name
        self._worker.start()
        return True

    def stop(self) -> None:
        """End the show (the motion playing eases to rest through the app's stop)."""
        if self._worker is not None and self._worker.is_running():
            self._worker.cancel()
            self.app.stop()

    def _ended(self, why: str) -> None:
        self.playing = None
        self.showEnded.emit(why)

    def shutdown(self) -> None:
        if self._worker is not None:
            self._worker.cancel()
            self._worker.wait(5000)
        if self._tmp is not None:
            self._tmp.cleanup()
