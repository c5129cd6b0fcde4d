"""The e-stop over every dialog with real X input: Xvfb, a window manager, xdotool.

Opt-in (``UPG_X11_TESTS=1``; needs ``Xvfb``, ``openbox`` and ``xdotool``, e.g.
``apt-get install xvfb openbox xdotool``): the suite itself runs offscreen,
where tests/test_app_estop_dialogs.py drives the same dialogs through Qt's
window-system path. This one checks what a user at a real X display gets:
key presses go to the window the window manager focused, and a click lands on
whatever window is on top at that point of the screen.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

TOOLS = ("Xvfb", "openbox", "xdotool")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(os.environ.get("UPG_X11_TESTS") != "1", reason="real-X11 e-stop test: set UPG_X11_TESTS=1"),
    pytest.mark.skipif(not all(shutil.which(t) for t in TOOLS), reason=f"needs {', '.join(TOOLS)} on PATH"),
]
DRIVER = Path(__file__).resolve().parent / "x11_estop_driver.py"


@pytest.fixture
def x_display():
    display = f":{90 + os.getpid() % 100}"
    server = subprocess.Popen(["Xvfb", display, "-screen", "0", "1920x1200x24"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    env = dict(os.environ, DISPLAY=display)
    deadline = time.monotonic() + 20
    while subprocess.run(["xdotool", "getmouselocation"], env=env, capture_output=True).returncode != 0:
        assert time.monotonic() < deadline and server.poll() is None, "Xvfb did not start"
        time.sleep(0.1)
    wm = subprocess.Popen(["openbox"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)   # openbox takes over the screen (nothing to wait on but its start-up)
    yield env
    wm.terminate()
    server.terminate()
    wm.wait(10)
    server.wait(10)


def test_estop_over_every_dialog_with_real_x_input(x_display, tmp_path):
    env = dict(x_display, QT_QPA_PLATFORM="xcb", MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, str(DRIVER), str(tmp_path / "settings.ini")], env=env,
                          capture_output=True, text=True, timeout=400, cwd=DRIVER.parent.parent)
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert proc.returncode == 0 and lines and lines[0] == {"ready": True}, proc.stderr[-3000:]
    cases = lines[1:]
    assert len(cases) == 16
    for c in cases:
        assert c["playing"] and c["dialog"] and c["dialog_active"], c
        assert c["engine_latched"], c
        assert ("Escape" if c["how"] == "key" else "STOP button") in c["reason"], c
        assert c["escape_closed_it"], c
        if c["how"] == "click":
            assert c["open_after_click"], c       # the click stops; it does not answer the dialog
