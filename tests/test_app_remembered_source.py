"""The control room remembers its live source (a UDP stream, a camera, a file) and starts it again.

Until 24 Dec every start began on the demo performer, whatever the puppeteer had chosen, and the
Live skeleton panel showed "demo" even when ``--source udp`` was running.
"""

from __future__ import annotations

import socket

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings  # noqa: E402

from app.__main__ import SOURCE_KIND_CHOICES, build_parser, create_window  # noqa: E402
from app.live_feed import SOURCE_KINDS  # noqa: E402


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(settings, *flags):
    return create_window(build_parser().parse_args(["--port", "none", "--no-demo-motion", *flags]), settings)


def _close(win):
    win.shutdown()
    win.close()


def test_the_command_line_kinds_are_the_feeds():
    assert SOURCE_KIND_CHOICES == SOURCE_KINDS


def test_the_last_live_source_starts_again_and_the_panel_shows_it(qtbot, tmp_path):
    settings = QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat)
    model, win = _start(settings)
    address = f"127.0.0.1:{_free_udp_port()}"
    try:
        assert model.feed.kind == "demo"
        win.skeleton.source_combo.setCurrentText("udp")
        win.skeleton.argument_edit.setText(address)
        win.skeleton.use_button.click()
        assert (model.feed.kind, model.feed.argument) == ("udp", address)
    finally:
        _close(win)
    model, win = _start(settings)                              # a restart, no --source
    try:
        assert (model.feed.kind, model.feed.argument) == ("udp", address)
        assert win.skeleton.source_combo.currentText() == "udp"
        assert win.skeleton.argument_edit.text() == address
        assert not model.errors.entries
    finally:
        _close(win)
    model, win = _start(settings, "--source", "demo")         # the command line wins
    try:
        assert model.feed.kind == "demo" and win.skeleton.source_combo.currentText() == "demo"
    finally:
        _close(win)


def test_a_remembered_source_that_cannot_open_is_said_and_the_demo_runs(qtbot, tmp_path):
    settings = QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat)
    gone = tmp_path / "take_moved_away.bvh"
    settings.setValue("source/kind", "file")
    settings.setValue("source/argument", str(gone))
    model, win = _start(settings)
    try:
        assert model.feed.kind == "demo"
        messages = [e.message for e in model.errors.entries]
        assert any(f"live source file {gone}" in m and "the demo performer feeds the skeleton" in m
                   for m in messages), messages
    finally:
        _close(win)


def test_an_unknown_source_kind_is_a_usage_error(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--source", "kinect2"])
    assert "--source" in capsys.readouterr().err


def test_no_servos_is_remembered_as_no_servos(qtbot, tmp_path, monkeypatch):
    # --port none was saved as "", and the next start connected the servo emulator.
    from app.model import AppModel

    settings = QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat)
    model, win = _start(settings)                              # --port none
    _close(win)
    assert settings.value("servo/port") == "none"
    ports = []
    monkeypatch.setattr(AppModel, "start_demo", lambda self, port=None, source="demo", then=None, argument="":
                        ports.append(port))
    model, win = create_window(build_parser().parse_args(["--no-demo-motion"]), settings)     # a restart
    try:
        assert ports == [None] and win.servos.port_combo.currentText() != "none"
    finally:
        _close(win)
