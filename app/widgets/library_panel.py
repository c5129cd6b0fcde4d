"""Motion library: names, tags, metrics; new, open, save, save as, import, rename, delete,
with unsaved-changes protection (asked before anything would drop unsaved edits)."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtWidgets import (QFileDialog, QGridLayout, QHeaderView, QInputDialog, QLabel, QMessageBox, QPushButton,
                               QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget)

COLUMNS = ("name", "tags", "learner", "error %", "length s", "model")
LIBRARY_FILTER = "Motion libraries (*.upglib *.zip *.json);;All files (*)"
RECORDING_FILTER = "Recordings (*.txt *.bvh *.csv);;All files (*)"
JOINT_MAP_FILTER = "Joint maps (*.toml);;All files (*)"


def start_dir(model) -> str:
    """Where file dialogs open: the open library's folder, else the user's home (never the
    folder the app was started from, which was the source checkout)."""
    path = model.library.path
    if path is not None and Path(path).parent.is_dir():
        return str(Path(path).parent)
    return str(Path.home())


def confirm_discard(parent: QWidget, model) -> bool:
    """True when there is nothing unsaved, or the user chose to save or to discard it."""
    if not model.dirty:
        return True
    answer = QMessageBox.question(
        parent, "Unsaved changes", "The motion library has unsaved changes. Save them first?",
        QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel, QMessageBox.Save)
    if answer == QMessageBox.Save:
        if model.library.path is None:
            path, _ = QFileDialog.getSaveFileName(parent, "Save motion library", start_dir(model), LIBRARY_FILTER)
            if not path:
                return False
            return model.save_library(path)
        return model.save_library()
    return answer == QMessageBox.Discard


class LibraryPanel(QWidget):
    def __init__(self, model, parent: QWidget | None = None):
        super().__init__(parent)
        self._model = model
        self.path_label = QLabel()
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QTableWidget.NoEditTriggers)
        self.table.setSelectionBehavior(QTableWidget.SelectRows)
        self.table.setSelectionMode(QTableWidget.SingleSelection)
        # Sized to content: every column but the name as wide as its values, the name takes the rest.
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeToContents)
        header.setSectionResizeMode(0, QHeaderView.Stretch)
        self.buttons = {}
        row = QGridLayout()
        for k, (key, text) in enumerate( (("new", "New"), ("open", "Open..."), ("save", "Save"), ("save_as", "Save as..."),
                          ("import", "Import..."), ("rename", "Rename..."), ("delete", "Delete"))):
            b = QPushButton(text)
            self.buttons[key] = b
            row.addWidget(b, k // 4, k % 4)
        layout = QVBoxLayout(self)
        layout.addWidget(self.path_label)
        layout.addWidget(self.table, 1)
        layout.addLayout(row)
        self.buttons["new"].clicked.connect(self.new)
        self.buttons["open"].clicked.connect(self.open)
        self.buttons["save"].clicked.connect(self.save)
        self.buttons["save_as"].clicked.connect(self.save_as)
        self.buttons["import"].clicked.connect(self.import_recording)
        self.buttons["rename"].clicked.connect(self.rename)
        self.buttons["delete"].clicked.connect(self.delete)
        self.table.itemSelectionChanged.connect(self._selected)
        model.libraryChanged.connect(self.reload)
        model.selectionChanged.connect(self._show_selection)
        model.rigNotRecognised.connect(self._rig_not_recognised)
        self.reload()

    # --- view ------------------------------------------------------------------
    def reload(self) -> None:
        lib = self._model.library
        star = " *" if lib.dirty else ""
        count = f"{len(lib)} motion{'' if len(lib) == 1 else 's'}"
        self.path_label.setText(f"{lib.path or '(unsaved library)'}{star}: {count}")
        self.table.blockSignals(True)
        self.table.setRowCount(len(lib))
        for r, m in enumerate(lib):
            err = m.metrics.get("nrmse_mean")
            values = (m.name, ", ".join(m.tags), m.optimiser or "-", "-" if err is None else f"{err:.2f}",
                      f"{m.duration:.1f}", "trained" if m.model is not None else "-")
            for c, text in enumerate(values):
                self.table.setItem(r, c, QTableWidgetItem(text))
        self.table.blockSignals(False)
        self._show_selection(self._model.selected or "")

    def _show_selection(self, name: str) -> None:
        names = self._model.library.names()
        self.table.blockSignals(True)
        if name in names:
            self.table.selectRow(names.index(name))
        else:
            self.table.clearSelection()
        self.table.blockSignals(False)

    def _selected(self) -> None:
        rows = self.table.selectionModel().selectedRows()
        if rows:
            self._model.select(self._model.library.names()[rows[0].row()])

    # --- actions ---------------------------------------------------------------------
    def new(self) -> None:
        if confirm_discard(self, self._model):
            self._model.new_library()

    def open(self) -> None:
        if not confirm_discard(self, self._model):
            return
        path, _ = QFileDialog.getOpenFileName(self, "Open motion library", start_dir(self._model), LIBRARY_FILTER)
        if path:
            self._model.open_library(path)

    def save(self) -> None:
        if self._model.library.path is None:
            self.save_as()
        else:
            self._model.save_library()

    def save_as(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save motion library", start_dir(self._model), LIBRARY_FILTER)
        if path:
            self._model.save_library(path)

    def import_recording(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Import recording", start_dir(self._model), RECORDING_FILTER)
        if path:
            self._model.import_file(path)

    def _rig_not_recognised(self, path: str, message: str) -> None:
        """An imported rig's arm joints were not recognised: offer a joint map, then import again with it."""
        joint_map = self.choose_joint_map(path, message)
        if joint_map:
            self._model.import_file(path, joint_map=joint_map)

    def choose_joint_map(self, path: str, message: str) -> str | None:
        """Ask for a joint map (what was found is in the details); the chosen file, or None."""
        return self.pick_joint_map_file(path) if self.ask_for_joint_map(path, message) else None

    def ask_for_joint_map(self, path: str, message: str) -> bool:
        """The question: True when the user wants to choose a joint map."""
        box = QMessageBox(QMessageBox.Warning, "Joints not recognised",
                          f"{Path(path).name}: the arm joints of this rig were not recognised, so no "
                          "angles can be computed. Nothing was imported.", QMessageBox.Cancel, self)
        box.setInformativeText('Choose a joint map: a TOML file with one line per role, such as\n'
                               'left_elbow = "Elbow_Lft"\n(roles and examples: docs/formats.md; the details '
                               'list the joints found and the nearest names per role).')
        box.setDetailedText(message)
        choose = box.addButton("Choose joint map...", QMessageBox.AcceptRole)
        box.exec()
        return box.clickedButton() is choose

    def pick_joint_map_file(self, path: str) -> str | None:
        """The file dialog for a joint map, opened beside the recording; the file, or None."""
        chosen, _ = QFileDialog.getOpenFileName(self, "Joint map for " + Path(path).name, str(Path(path).parent),
                                                JOINT_MAP_FILTER)
        return chosen or None

    def rename(self) -> None:
        old = self._model.selected
        if old is None:
            return
        new, ok = QInputDialog.getText(self, "Rename motion", "New name:", text=old)
        if ok and new.strip() and new.strip() != old:
            self._model.rename_motion(old, new.strip())

    def delete(self) -> None:
        name = self._model.selected
        if name is None:
            return
        answer = QMessageBox.question(self, "Delete motion", f"Delete {name!r} from the library?",
                                      QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
        if answer == QMessageBox.Yes:
            self._model.delete_motion(name)
