"""The control-room main window: dockable panels around the joint-angle plots, and an
emergency-stop bar that no layout can hide.

The window owns no domain state: it builds every panel from the app model,
drives the 30 Hz frame timer that samples telemetry and redraws the plots, and
remembers its layout (and the last library, port and robot profile) in QSettings.
"""

from __future__ import annotations


from PySide6.QtCore import QSettings, QSize, Qt, QTimer
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QDockWidget, QLabel, QMainWindow, QScrollArea, QToolBar, QVBoxLayout, QWidget

from app.estop_guard import EStopGuard
from app.widgets.angle_plots import AnglePlotsPanel
from app.widgets.error_banner import ErrorBanner
from app.widgets.error_log import ErrorLogPanel
from app.widgets.estop import EmergencyStopBar
from app.widgets.game_panel import GamePanel
from app.widgets.library_panel import LibraryPanel, confirm_discard
from app.widgets.optimiser_panel import OptimiserPanel
from app.widgets.preview_panel import PreviewPanel
from app.widgets.servo_panel import ServoPanel
from app.widgets.show_panel import add_show_dock
from app.widgets.skeleton_view import SkeletonPanel
from app.widgets.timeline import TimelinePanel
from app.widgets.training_panel import TrainingPanel
from app.dock_tabs import hide_stale_tab_bars
from app.widgets.transport import TransportBar

#: Frame timer rate: telemetry sampling and plot redraws (PlotJuggler / acconeer pattern).
FRAME_MS = 30   # 33 per second: >= 30 redraws/s with a little room for a late tick
SETTINGS_VERSION = 1
#: Panels that are not put in a scroll area: the preview scales its image to the dock.
UNSCROLLED_DOCKS = frozenset({"preview"})


def first_run_size(available: QSize) -> QSize:
    """The window's size on a first run: 1600x1000, or the screen's free area where that is smaller.

    A window larger than a laptop's screen (1366x768) put the bottom docks, and on some window
    managers the Re-arm button, off the screen.
    """
    return QSize(min(1600, available.width()), min(1000, available.height()))


class _FillLayout(QVBoxLayout):
    """A layout that never asks for a height for its width (see :func:`_scrolled`)."""

    def hasHeightForWidth(self) -> bool:   # noqa: N802 - Qt's name
        return False


def _scrolled(widget: QWidget) -> QScrollArea:
    """A tall panel in a scroll area: its dock can be short without squeezing its content.

    The panel fills the dock down to its minimum size and scrolls only below that. It sits in a
    holder whose layout has no height-for-width: a word-wrapped label made the scroll area size
    the panel to its preferred height instead (the timeline's plot at its 400-odd px size hint in a
    274 px dock, its trims row scrolled out of sight).
    """
    holder = QWidget()
    layout = _FillLayout(holder)
    layout.setContentsMargins(0, 0, 0, 0)
    layout.addWidget(widget)
    area = QScrollArea()
    area.setWidget(holder)
    area.setWidgetResizable(True)
    area.setFrameShape(QScrollArea.NoFrame)
    return area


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
        self.error_banner = ErrorBanner(model, lambda: self.show_dock("errors"))
        central = QWidget()
        central_layout = QVBoxLayout(central)
        central_layout.setContentsMargins(0, 0, 0, 0)
        central_layout.setSpacing(0)
        central_layout.addWidget(self.error_banner)
        central_layout.addWidget(self.plots, 1)
        self.setCentralWidget(central)
        self.skeleton = SkeletonPanel(model)
        self.preview = PreviewPanel(model)
        self.training = TrainingPanel(model)
        self.optimiser = OptimiserPanel(model)
        self.servos = ServoPanel(model)
        self.library = LibraryPanel(model)
        self.transport = TransportBar(model, self.optimiser.train)
        self.errors = ErrorLogPanel(model)
        self.timeline = TimelinePanel(model)
        self.docks: dict[str, QDockWidget] = {}
        self._areas: dict[str, Qt.DockWidgetArea] = {}
        # One line per panel: key, title, widget, area (default_layout() arranges the known ones).
        self._dock("skeleton", "Live skeleton", self.skeleton, Qt.LeftDockWidgetArea)
        self._dock("library", "Motion library", self.library, Qt.LeftDockWidgetArea)
        self._dock("optimiser", "Optimiser", self.optimiser, Qt.LeftDockWidgetArea)
        self._dock("preview", "MuJoCo preview", self.preview, Qt.RightDockWidgetArea)
        self._dock("servos", "Servos", self.servos, Qt.RightDockWidgetArea)
        self._dock("transport", "Transport", self.transport, Qt.BottomDockWidgetArea)
        self._dock("training", "Training", self.training, Qt.BottomDockWidgetArea)
        self._dock("errors", "Errors", self.errors, Qt.BottomDockWidgetArea)
        self._dock("timeline", "Motion timeline", self.timeline, Qt.TopDockWidgetArea)
        self._dock("game", "Game", GamePanel.for_app(model, settings), Qt.RightDockWidgetArea)
        self.show_panel = add_show_dock(self)
        # The Transport's buttons (Stop among them) never scroll out of its dock: shrunk once, the
        # window kept the dock squashed when it grew again (and at the next start), Stop half hidden.
        w, h = self.transport.buttons_size()
        bar = self.style().pixelMetric(self.style().PixelMetric.PM_ScrollBarExtent)   # a scroll bar may show
        self.docks["transport"].widget().setMinimumSize(w + bar, h + bar)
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
        #: Panels added later redraw from the frame timer too: ``fn(frame_number)``, each
        #: checking its own visibility (see on_frame).
        self.frame_listeners: list = [self.timeline.refresh, self.transport.refresh]
        self.frame_timer = QTimer(self)
        self.frame_timer.setTimerType(Qt.PreciseTimer)
        self.frame_timer.timeout.connect(self.on_frame)
        self.frame_timer.start(FRAME_MS)
        self._shut = False
        self._sizes_pending = False
        self._layout_pending = False
        self._first_run_size: QSize | None = None
        self.restore_settings()
        self._update_title()

    # --- building ---------------------------------------------------------------
    def _dock(self, key: str, title: str, widget, area) -> QDockWidget:
        if not isinstance(widget, QScrollArea) and key not in UNSCROLLED_DOCKS:
            # Each panel scrolls inside its dock, so the window's minimum size is the docks' small
            # minimum, not the sum of every panel's: the control room fits a 1280x720 laptop screen.
            widget = _scrolled(widget)
        dock = QDockWidget(title, self)
        dock.setObjectName(f"dock_{key}")
        dock.setWidget(widget)
        self.addDockWidget(area, dock)
        self.docks[key] = dock
        self._areas[key] = area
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
        view_menu.addSeparator()
        self.reset_layout_action = QAction("&Reset layout", self)
        self.reset_layout_action.triggered.connect(self.default_layout)
        view_menu.addAction(self.reset_layout_action)

    def show_dock(self, key: str) -> None:
        dock = self.docks[key]
        dock.show()
        dock.raise_()

    # --- running ----------------------------------------------------------------------
    def on_frame(self) -> None:
        """30 Hz: sample the telemetry and redraw what changed (pull, never push)."""
        self.model.sample()
        # A panel that cannot be seen (closed, or a tab behind another) is not redrawn.
        if self.frames % 2 == 0 and self.skeleton.isVisible():
            self.skeleton.refresh()  # 15 per second: half the feed's rate is smooth enough for a pose
        if self.plots.isVisible():
            self.plots.refresh()
        if self.training.isVisible():
            self.training.refresh()
        for refresh in self.frame_listeners:
            refresh(self.frames)
        self.frames += 1
        engine = self.model.engine
        if engine is not None and self.frames % 10 == 0:
            st = engine.state
            text = (f"engine {st.mode}{' ' + st.motion if st.motion else ''} | "
                    f"{st.tick_stats.mean_rate_hz:.0f} Hz | feed {self.model.feed.frame_rate():.0f} fps")
            if text != self.status_label.text():
                self.status_label.setText(text)

    def _error(self, message: str, detail: str) -> None:
        self.statusBar().showMessage(f"Error: {message} (see the Errors panel)", 15000)

    def _update_title(self) -> None:
        lib = self.model.library
        name = lib.path.name if lib.path is not None else "untitled"
        self.setWindowTitle(f"UPG Puppetry control room - {name}{' *' if lib.dirty else ''}")

    # --- settings -------------------------------------------------------------------------
    def restore_settings(self) -> None:
        s = self.settings
        # A hand-edited or damaged settings file holds text where Qt saved bytes: ignored, the defaults
        # are used (restoreState raised a TypeError and the control room did not start).
        geometry = _saved_bytes(s.value("window/geometry"))
        state = _saved_bytes(s.value("window/state"))
        if geometry is None or not self.restoreGeometry(geometry):
            self._first_run_size = first_run_size(self.screen().availableGeometry().size())
            self.resize(self._first_run_size)
        if state is None or not self.restoreState(state, SETTINGS_VERSION):
            if self.isVisible():
                self.default_layout()
            else:
                # Arranged once shown (showEvent): tab groups made and undone before the window is
                # shown leave their old tab bars drawn over the docks (Qt), "Training | Errors" twice.
                self._layout_pending = True
        self.estop_toolbar.show()  # whatever a saved layout says, the e-stop stays visible
        self.optimiser.remember(s)
        self.transport.remember(s)
        self.plots.remember(s)
        port = s.value("servo/port")
        if port and str(port).lower() != "none":
            self.servos.set_port(str(port))

    def default_layout(self) -> None:
        """The first-run arrangement (also *View > Reset layout*), sized for 1600x1000.

        The right column (preview over the servo table, which needs its 18 rows and
        8 columns) runs the full height; the left column (skeleton, library) runs
        down to the bottom area, which holds the transport beside the training
        plots; the timeline is above the joint angles. Panels added
        by other features (a key not named here) keep where ``_dock`` put them.
        """
        d = self.docks
        self.setCorner(Qt.TopRightCorner, Qt.RightDockWidgetArea)
        self.setCorner(Qt.BottomRightCorner, Qt.RightDockWidgetArea)
        self.setCorner(Qt.TopLeftCorner, Qt.LeftDockWidgetArea)
        self.setCorner(Qt.BottomLeftCorner, Qt.BottomDockWidgetArea)
        placed = {"skeleton": Qt.LeftDockWidgetArea, "library": Qt.LeftDockWidgetArea,
                  "optimiser": Qt.LeftDockWidgetArea, "preview": Qt.RightDockWidgetArea,
                  "servos": Qt.RightDockWidgetArea, "transport": Qt.BottomDockWidgetArea,
                  "training": Qt.BottomDockWidgetArea, "errors": Qt.BottomDockWidgetArea,
                  "timeline": Qt.TopDockWidgetArea}
        for key, area in placed.items():
            if key in d:
                d[key].setFloating(False)
                self.addDockWidget(area, d[key])
                d[key].show()
        self.splitDockWidget(d["skeleton"], d["library"], Qt.Vertical)
        self.tabifyDockWidget(d["library"], d["optimiser"])
        self.splitDockWidget(d["preview"], d["servos"], Qt.Vertical)
        self.splitDockWidget(d["transport"], d["training"], Qt.Horizontal)
        self.tabifyDockWidget(d["training"], d["errors"])
        # Other panels are tabbed behind the main one of the area they asked for.
        behind = {Qt.LeftDockWidgetArea: "optimiser", Qt.RightDockWidgetArea: "servos",
                  Qt.BottomDockWidgetArea: "errors", Qt.TopDockWidgetArea: "timeline"}
        for key, dock in d.items():
            if key not in placed:
                host = behind.get(self._areas.get(key, Qt.BottomDockWidgetArea), "errors")
                if host in d:
                    dock.setFloating(False)
                    dock.show()
                    self.tabifyDockWidget(d[host], dock)
        for key in ("library", "training", "servos", "timeline"):
            if key in d:
                d[key].raise_()
        self.estop_toolbar.show()
        if self.isVisible():
            self._default_sizes()
        else:   # dock sizes only take once the window has its layout: see showEvent
            self._sizes_pending = True
        # Qt leaves the old groups' tab bars drawn over the panels (app/dock_tabs.py): once the
        # new layout is in place, they are hidden.
        for delay_ms in (0, 200, 1000):      # once more after a loaded machine has laid it out
            QTimer.singleShot(delay_ms, lambda: hide_stale_tab_bars(self))

    def _default_sizes(self) -> None:
        d = self.docks
        height = max(self.height(), 600)
        self.resizeDocks([d["preview"], d["servos"]], [300, height - 300], Qt.Vertical)
        self.resizeDocks([d["skeleton"], d["library"]], [300, 320], Qt.Vertical)
        self.resizeDocks([d["preview"], d["skeleton"]], [self.servos.preferred_width(), 380], Qt.Horizontal)
        self.resizeDocks([d["transport"], d["training"]], [360, 700], Qt.Horizontal)
        self.resizeDocks([d["training"]], [self.training.preferred_height()], Qt.Vertical)
        if "timeline" in d:
            self.resizeDocks([d["timeline"]], [290], Qt.Vertical)

    def use_size(self, width: int, height: int) -> None:
        """Resize to exactly this (``--size``), not to the screen's free area at the first show."""
        self._first_run_size = None
        self.resize(width, height)

    def showEvent(self, event) -> None:
        super().showEvent(event)
        if self._layout_pending:
            self._layout_pending = False
            self.default_layout()
            fit = self._first_run_size
            if fit is not None and (self.width() > fit.width() or self.height() > fit.height()):
                # before the layout every dock sat in its first area, and their minimum heights
                # added up past a laptop screen's: the window is brought back inside the screen
                self.resize(min(self.width(), fit.width()), min(self.height(), fit.height()))
        if self._sizes_pending:
            self._sizes_pending = False
            self._default_sizes()

    def save_settings(self) -> None:
        s = self.settings
        s.setValue("window/geometry", self.saveGeometry())
        s.setValue("window/state", self.saveState(SETTINGS_VERSION))
        # "none": started with --port none or disconnected, so the next start connects nothing either
        # (saved as "", it connected the emulator)
        s.setValue("servo/port", self.model.port_wanted or "none")
        s.setValue("robot/profile", remembered_profile(self.model.profile))
        if self.model.feed.kind:
            s.setValue("source/kind", self.model.feed.kind)
            s.setValue("source/argument", self.model.feed.argument)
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


def remembered_profile(profile) -> str:
    """What the settings keep of a robot profile: a built-in's name, else the file it was loaded from.

    Its name alone brought a profile given by path back as "unknown robot", and the control room then
    fell back to the Bioloid's calibration for that robot's servos.
    """
    from pathlib import Path

    from core.robot import ROBOTS_DIR

    path = Path(profile.path) if profile.path else None
    if path is None or not path.is_file():
        return profile.name
    path = path.resolve()
    return profile.name if path.parent == Path(ROBOTS_DIR).resolve() else str(path)


def _saved_bytes(value):
    """A QSettings value Qt saved as bytes (geometry, dock state), else None."""
    from PySide6.QtCore import QByteArray

    return value if isinstance(value, (QByteArray, bytes, bytearray)) and len(value) else None
