"""The app model: the small objects the control room is made of, put together.

=====================  =====================================================  ==========================
object                 owns                                                   module
=====================  =====================================================  ==========================
``hub``                the hop to the GUI thread, errors, status, workers     :mod:`app.hub`
``document``           the open library, the selection, edits and trims       :mod:`app.library_document`
``engine_control``     the engine host, safety latch, servos, transport,      :mod:`app.engine_control`
                       telemetry
``trainer``            training / comparison jobs in the warm process         :mod:`app.training_service`
``recorder``           takes from the live feed, imported recordings          :mod:`app.recorder`
``feed``               the live source thread                                 :mod:`app.live_feed`
=====================  =====================================================  ==========================

Each object owns its state and talks to the others through their methods;
none reaches into another's attributes. :class:`AppModel` builds them and
forwards a fixed list of names (:data:`_FORWARD`) so that the widgets keep
talking to one ``model`` as before: ``model.play_selected`` is
``model.engine_control.play_selected``, ``model.libraryChanged`` is
``model.document.libraryChanged``. Nothing else lives here but start-up and
shut-down.
"""

from __future__ import annotations

import sys
from typing import Callable

from PySide6.QtCore import QObject, Signal

from app.engine_control import EngineControl
from app.engine_host import EMULATOR_PORT
from app.hub import AppHub
from app.library_document import LibraryDocument
from app.live_feed import LiveFeed
from app.recorder import Recorder
from app.training_service import TrainingService
from core.capture import live_robot as _kernels  # noqa: F401 - loads the numba kernels before any engine runs
from core.robot import RobotProfile, load_profile

#: component -> the names the model forwards to it (attributes, methods and signals).
_FORWARD = {
    "hub": ("errors", "post", "report_error", "errorRaised", "statusMessage", "run_worker", "workers"),
    "document": ("library", "selected", "dirty", "selected_motion", "select", "demonstration_at", "new_library",
                 "open_library", "save_library", "add_motion", "rename_motion", "delete_motion", "take_name",
                 "set_trim", "clear_trims", "libraryChanged", "selectionChanged"),
    "engine_control": ("host", "engine", "telemetry", "estop_latched", "estop_reason", "port_wanted",
                       "connecting", "playing_name", "connect_servos", "disconnect_servos", "emergency_stop",
                       "rearm", "sync_safety", "play_selected", "seek", "hold_loop", "finish", "blend_to_next",
                       "stop", "mirror", "set_modulation", "sample", "safetyChanged", "engineChanged"),
    "trainer": ("training", "training_settings", "last_result", "training_outcome", "training_process",
                "is_training", "train", "compare", "cancel_training", "wait_training", "seed_demo_motion",
                "trainingStarted", "trainingProgress", "trainingFinished", "trainingEnded", "comparisonRow"),
    "recorder": ("start_recording", "stop_recording", "import_file", "recordingChanged", "rigNotRecognised"),
}


def _forward(component: str, name: str) -> property:
    def get(self):
        return getattr(getattr(self, component), name)

    def set_(self, value):
        setattr(getattr(self, component), name, value)

    return property(get, set_, doc=f"``{component}.{name}``")


class AppModel(QObject):
    """The control room's model: builds its parts and forwards their public names.

    Parameters
    ----------
    profile : RobotProfile or str
    preview : bool
        Run the MuJoCo preview (and its render thread).

    Signals
    -------
    sourceChanged(str)
        The live source label. (Every other signal belongs to a part: see :data:`_FORWARD`.)
    """

    sourceChanged = Signal(str)

    @property
    def _watch(self):
        """``hub.watch`` under its old name (the Game panel's model reports command errors with it)."""
        return self.hub.watch

    def __init__(self, profile: RobotProfile | str = "bioloid", preview: bool = True, parent=None):
        super().__init__(parent)
        # Short GIL switch interval from the start (the engine sets it too, but only once its
        # sinks are open): the feed and the engine threads must get the GIL within
        # milliseconds while the GUI runs Python.
        self._prev_switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0005)
        self.profile = profile if isinstance(profile, RobotProfile) else load_profile(profile)
        self.hub = AppHub(self)
        self.feed = LiveFeed(self.profile, on_error=lambda m, d: self.hub.post(lambda: self.hub.report_error(m, d)))
        self.document = LibraryDocument(self.hub, self.profile, self)
        self.engine_control = EngineControl(self.hub, self.profile, self.feed, self.document, preview, self)
        self.trainer = TrainingService(self.hub, self.profile, self.document, self.engine_control._play, self)
        self.recorder = Recorder(self.hub, self.profile, self.feed, self.document, self)

    # --- startup / shutdown -------------------------------------------------------------
    def start_demo(self, port: str | None = EMULATOR_PORT, source: str = "demo",
                   then: Callable[[], None] | None = None, argument: str = "") -> None:
        """Demo source, MuJoCo preview and (by default) the servo emulator; ``then`` runs once connected.

        ``source`` and ``argument`` name the live source (the one remembered from the last run, say);
        one that cannot be opened is reported and the demo performer feeds the skeleton instead.
        """
        try:
            self.set_source(source, argument)
        except Exception as exc:
            if source == "demo" and not argument:
                self.hub.report_error(f"live source: {exc}")
            else:
                where = f"{source} {argument}".strip()
                self.hub.report_error(f"live source {where}: {exc}; the demo performer feeds the skeleton "
                                      "instead (choose the source in the Live skeleton panel)")
                try:
                    self.set_source("demo")
                except Exception as exc2:
                    self.hub.report_error(f"live source: {exc2}")
        self.engine_control.connect_servos(port, then)

    def set_source(self, kind: str, argument: str = "") -> None:
        self.feed.start(kind, argument)
        self.sourceChanged.emit(self.feed.label)

    def shutdown(self, timeout: float = 10.0) -> None:
        """Stop the feed, training and engine (servos torque off). Called once, at exit."""
        self.feed.stop()
        self.trainer.cancel_training()
        self.engine_control.shutdown(timeout)
        self.feed.join(1.0)
        self.trainer.shutdown(2000)
        sys.setswitchinterval(self._prev_switch)


for _component, _names in _FORWARD.items():
    for _name in _names:
        setattr(AppModel, _name, _forward(_component, _name))
del _component, _names, _name
