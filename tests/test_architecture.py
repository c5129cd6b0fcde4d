"""The core never imports Qt: every core module imports with Qt made unimportable."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_SCRIPT = r"""
import importlib, pkgutil, sys

class NoQt:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("PySide6", "PyQt5", "PyQt6", "shiboken6", "pyqtgraph"):
            raise ImportError(f"core must not import Qt ({name})")
        return None

sys.meta_path.insert(0, NoQt())
import core
failed = []
for info in pkgutil.walk_packages(core.__path__, "core."):
    try:
        importlib.import_module(info.name)
    except ImportError as exc:
        failed.append(f"{info.name}: {exc}")
print("\n".join(failed))
sys.exit(1 if failed else 0)
"""


def test_core_imports_without_qt():
    r = subprocess.run([sys.executable, "-c", _SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr


def test_every_cli_command_has_help():
    from core.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    expected = {"angles", "train", "bench", "library", "play", "render", "estop", "servo-emulator", "mirror", "record"}
    assert expected <= set(sub.choices)
    for name, p in sub.choices.items():
        if name != "bench":
            assert p.format_help().startswith("usage: python -m core " + name)
