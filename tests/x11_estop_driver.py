"""Driver for tests/test_app_estop_x11.py: the real control room under a real X server.

Run by that test as a child process (``QT_QPA_PLATFORM=xcb``, Xvfb and a window
manager running). It opens each dialog while a motion plays on the servo
emulator, sends real X input with ``xdotool`` (a key press to the focused
window, a pointer click on the STOP button's place on the screen), and prints
one JSON line per case: did the engine latch, did Escape close the dialog.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path


def main(settings_path: str) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from PySide6.QtCore import QEventLoop, QTimer
    from PySide6.QtWidgets import QApplication, QDialog

    from app.__main__ import build_parser, create_window
    from app.training import train_demo
    from core.optim.fast import FastSettings

    app = QApplication([])
    args = build_parser().parse_args(["--settings", settings_path, "--no-demo-motion", "--port", "emulator"])
    model, win = create_window(args)
    win.resize(1400, 900)
    win.move(0, 0)
    win.show()

    def wait(predicate, ms: int = 30000) -> bool:
        deadline = time.monotonic() + ms / 1000
        while not predicate():
            if time.monotonic() > deadline:
                return False
            loop = QEventLoop()
            QTimer.singleShot(20, loop.quit)
            loop.exec()
        return True

    def dialogs():
        return [w for w in QApplication.topLevelWidgets() if isinstance(w, QDialog) and w.isVisible()]

    def xdotool(*words: str) -> None:
        subprocess.run(["xdotool", *words], check=True, timeout=10)

    def case(name: str, open_dialog, how: str, dirty: bool) -> dict:
        if model.estop_latched:
            model.rearm()
            wait(lambda: not model.estop_latched and not model.engine.state.estop_latched)
        if dirty:
            model.library.mark_dirty()
        else:
            model.library.dirty = False
        model.play_selected(loop=True)
        out = {"case": name, "how": how, "playing": wait(lambda: model.engine.state.mode == "play")}

        def act():
            try:
                out["dialog"] = wait(lambda: bool(dialogs()))
                dialog = dialogs()[0]
                out["dialog_active"] = wait(dialog.isActiveWindow, 5000)
                if how == "key":
                    xdotool("key", "Escape")
                else:
                    button = win.estop_bar.stop_button
                    at = button.mapToGlobal(button.rect().center())
                    xdotool("mousemove", str(at.x()), str(at.y()), "click", "1")
                out["engine_latched"] = wait(lambda: model.engine.state.estop_latched, 10000)
                out["reason"] = model.estop_reason
                if how != "key":
                    out["open_after_click"] = dialog.isVisible()
                    wait(dialog.isActiveWindow, 5000)
                    xdotool("key", "Escape")
                out["escape_closed_it"] = wait(lambda: not dialog.isVisible(), 5000)
            finally:
                for d in dialogs():
                    d.reject()

        QTimer.singleShot(0, act)
        open_dialog()
        return out

    def run():
        motion, _ = train_demo(model.profile, FastSettings(max_goals=4), 4.0, lambda i: True)
        model.add_motion(motion)
        ready = wait(lambda: model.engine is not None and not model.connecting and model.host.port == "emulator",
                     60000)
        print(json.dumps({"ready": ready}), flush=True)
        win.activateWindow()
        lib = win.library
        for name, open_dialog, dirty in (("unsaved changes", lib.new, True), ("save as", lib.save_as, True),
                                         ("open", lib.open, False), ("import", lib.import_recording, True),
                                         ("rename", lib.rename, True), ("delete", lib.delete, True),
                                         ("skeleton file", win.skeleton._browse, True),
                                         ("closing the window", win.close, True)):
            for how in ("key", "click"):
                print(json.dumps(case(name, open_dialog, how, dirty)), flush=True)
        win.shutdown()
        app.quit()

    QTimer.singleShot(100, run)
    return app.exec()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
