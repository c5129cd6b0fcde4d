"""The control-room main window: dockable panels around the joint-angle plots, and an
emergency-stop bar that no layout can hide.

The window owns no domain state: it builds every panel from the app model,
drives the 30 Hz frame timer that samples telemetry and redraws the plots, and
remembers its layout (and the last library, port and robot profile) in QSettings.
"""

from __future__ import annotations


from PySide6.QtCore import QSettings, Qt, QTimer
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QDockWidget, QLabel, QMainWindow, QToolBar

from app.estop_guard import EStopGuard
from app.widgets.angle_plots import AnglePlotsPanel
from app.widgets.error_log import ErrorLogPanel
from app.widgets.estop import EmergencyStopBar
from app.widgets.game_panel import GamePanel
from app.widgets.library_panel import LibraryPanel, confirm_discard
from app.widgets.optimiser_panel import OptimiserPanel
from app.widgets.preview_panel import PreviewPanel
from app.widgets.servo_panel import ServoPanel
from app.widgets.show_panel import add_show_dock
from app.widgets.skeleton_view import SkeletonPanel
from app.widgets.training_panel import TrainingPanel
from app.widgets.transport import TransportBar

#: Frame timer rate: telemetry sampling and plot redraws (PlotJuggler / acconeer pattern).
FRAME_MS = 30   # 33 per second: >= 30 redraws/s with a little room for a late tick
SETTINGS_VERSION = 1


class MainWindow(QMainWindow):
    """Parameters: the :class:`app.model.AppModel` and the QSettings to remember the layout in."""

    def __init__(self, model, settings: QSettings, parent=None):
        super().__init__(parent)
        self.model = model
        self.settings = settings
        self.setWindowTitle("UPG Puppetry control room")
        self.setObjectName("MainWindow")
        self.setDockNestingEnabled(True)
        self.setContextMenuPolicy(Qt.PreventContextMenu)  # no menu that could hide the e-stop bar

        self.estop_bar = EmergencyStopBar(model)
        self.estop_toolbar = QToolBar("Emergency stop")
        self.estop_toolbar.setObjectName("estopToolbar")
        self.estop_toolbar.setMovable(False)
        self.estop_toolbar.setFloatable(False)
        self.estop_toolbar.toggleViewAction().setEnabled(False)
        self.estop_toolbar.toggleViewAction().setVisible(False)
        self.estop_toolbar.addWidget(self.estop_bar)
        self.addToolBar(Qt.TopToolBarArea, self.estop_toolbar)

        self.plots = AnglePlotsPanel(model)
        self.setCentralWidget(self.plots)
        self.skeleton = SkeletonPanel(model)
        self.preview = PreviewPanel(model)
        self.training = TrainingPanel(model)
        self.optimiser = OptimiserPanel(model)
        self.servos = ServoPanel(model)
        self.library = LibraryPanel(model)
        self.transport = TransportBar(model, self.optimiser.train)
        self.errors = ErrorLogPanel(model)
        self.docks: dict[str, QDockWidget] = {}
        self._dock("skeleton", "Live skeleton", self.skeleton, Qt.LeftDockWidgetArea)
        self._dock("library", "Motion library", self.library, Qt.LeftDockWidgetArea)
        self._dock("preview", "MuJoCo preview", self.preview, Qt.RightDockWidgetArea)
        self._dock("servos", "Servos", self.servos, Qt.RightDockWidgetArea)
        self._dock("optimiser", "Optimiser", self.optimiser, Qt.LeftDockWidgetArea)
        self._dock("transport", "Transport", self.transport, Qt.BottomDockWidgetArea)
        self._dock("training", "Training", self.training, Qt.BottomDockWidgetArea)
        self._dock("errors", "Errors", self.errors, Qt.BottomDockWidgetArea)
        self._dock("game", "Game", GamePanel.for_app(model, settings), Qt.RightDockWidgetArea)
        self.tabifyDockWidget(self.docks["library"], self.docks["optimiser"])
        self.tabifyDockWidget(self.docks["training"], self.docks["errors"])
        self.show_panel = add_show_dock(self)
        self.docks["library"].raise_()
        self.docks["training"].raise_()
        self._menus()

        # Escape / Space and the STOP button over every dialog, menu and modal loop: an
        # application-wide event filter, and no Qt modality (see app/estop_guard.py).
        self.estop_guard = EStopGuard(self.estop_bar, self)
        self.estop_guard.install()

        self.status_label = QLabel()
        self.statusBar().addPermanentWidget(self.status_label)
        model.statusMessage.connect(lambda text: self.statusBar().showMessage(text, 8000))
        model.errorRaised.connect(self._error)
        model.selectionChanged.connect(lambda _: self._update_title())
        model.libraryChanged.connect(self._update_title)

        self.frames = 0
        self.frame_timer = QTimer(self)
        self.frame_timer.setTimerType(Qt.PreciseTimer)
        self.frame_timer.timeout.connect(self.on_frame)
        self.frame_timer.start(FRAME_MS)
        self._shut = False
        self.restore_settings()
        self._update_title()

    # --- building ---------------------------------------------------------------
    def _dock(self, key: str, title: str, widget, area) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(f"dock_{key}")
        dock.setWidget(widget)
        self.addDockWidget(area, dock)
        self.docks[key] = dock
        return dock

    def _menus(self) -> None:
        file_menu = self.menuBar().addMenu("&File")
        for text, slot, keys in (("&New library", self.library.new, QKeySequence.New),
                                 ("&Open library...", self.library.open, QKeySequence.Open),
                                 ("&Save library", self.library.save, QKeySequence.Save),
                                 ("Save library &as...", self.library.save_as, QKeySequence.SaveAs),
                                 ("&Import recording...", self.library.import_recording, None),
                                 ("&Quit", self.close, QKeySequence.Quit)):
            action = QAction(text, self)
            if keys is not None:
                action.setShortcut(keys)
            action.triggered.connect(slot)
            file_menu.addAction(action)
        view_menu = self.menuBar().addMenu("&View")
        for dock in self.docks.values():
            view_menu.addAction(dock.toggleViewAction())

    # --- running ----------------------------------------------------------------------
    def on_frame(self) -> None:
        """30 Hz: sample the telemetry and redraw what changed (pull, never push)."""
        self.model.sample()
        if self.frames % 2 == 0:
            self.skeleton.refresh()  # 15 per second: half the feed's rate is smooth enough for a pose
        self.plots.refresh()
        self.training.refresh()
        self.frames += 1
        engine = self.model.engine
        if engine is not None and self.frames % 10 == 0:
            st = engine.state
            self.status_label.setText(f"engine {st.mode}{' ' + st.motion if st.motion else ''} | "
                                      f"{st.tick_stats.mean_rate_hz:.0f} Hz | feed {self.model.feed.frame_rate():.0f} fps")

    def _error(self, message: str, detail: str) -> None:
        self.statusBar().showMessage(f"Error: {message} (see the Errors panel)", 15000)

    def _update_title(self) -> None:
        lib = self.model.library
        name = lib.path.name if lib.path is not None else "untitled"
        self.setWindowTitle(f"UPG Puppetry control room - {name}{' *' if lib.dirty else ''}")

    # --- settings -------------------------------------------------------------------------
    def restore_settings(self) -> None:
        s = self.settings
        geometry = s.value("window/geometry")
        state = s.value("window/state")
        if geometry is not None:
            self.restoreGeometry(geometry)
        else:
            self.resize(1600, 1000)
        if state is not None:
            self.restoreState(state, SETTINGS_VERSION)
        else:
            self.default_layout()
        self.estop_toolbar.show()  # whatever a saved layout says, the e-stop stays visible
        port = s.value("servo/port")
        if port:
            self.servos.set_port(str(port))

    def default_layout(self) -> None:
        """First-run proportions: a tall skeleton view, a wide training panel."""
        d = self.docks
        self.resizeDocks([d["skeleton"], d["library"]], [560, 300], Qt.Vertical)
        self.resizeDocks([d["preview"], d["servos"]], [330, 500], Qt.Vertical)
        self.resizeDocks([d["transport"], d["training"]], [420, 1180], Qt.Horizontal)
        self.resizeDocks([d["skeleton"], d["preview"]], [560, 420], Qt.Horizontal)

    def save_settings(self) -> None:
        s = self.settings
        s.setValue("window/geometry", self.saveGeometry())
        s.setValue("window/state", self.saveState(SETTINGS_VERSION))
        s.setValue("servo/port", self.model.port_wanted or "")
        s.setValue("robot/profile", self.model.profile.name)
        if self.model.library.path is not None:
            s.setValue("library/last", str(self.model.library.path))
        s.sync()

    def closeEvent(self, event) -> None:
        if not self._shut and not confirm_discard(self, self.model):
            event.ignore()
            return
        self.shutdown()
        event.accept()

    def shutdown(self) -> None:
        """Save the layout and stop every thread (servos torque off). Idempotent."""
        if self._shut:
            return
        self._shut = True
        self.estop_guard.uninstall()
        self.frame_timer.stop()
        self.save_settings()
        self.model.shutdown()
