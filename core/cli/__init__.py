"""Command-line entry point with auto-discovered subcommands.

Each module in this package that defines ``register(subparsers)`` adds one or
more subcommands; its parser must set ``func`` (``args -> int`` exit code) with
``parser.set_defaults(func=...)``. Discovery keeps subcommands in separate small
files so features can be added without touching a central list.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import Sequence

from core.errors import UPGError


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every discovered subcommand."""
    parser = argparse.ArgumentParser(
        prog="python -m core",
        description="UPG Puppetry core: capture, learn, play back and benchmark robot puppetry motions.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        try:
            module = importlib.import_module(f"{__name__}.{info.name}")
        except Exception as exc:  # one broken command must not take the others down
            print(f"warning: command module {info.name!r} failed to import: {exc!r}", file=sys.stderr)
            continue
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "estop":
        # The emergency stop must reach the bus fast: start it without importing every
        # other command (and numpy with them); see core/cli/estop.py.
        from core.cli import estop

        args = argparse.Namespace(func=lambda _a: estop.main(argv[1:]))
        return _run(args, stop_signals=False)   # nothing to stop: it sends one packet and reads back
    parser = build_parser()
    if argv and argv[0] == "bench":
        # argparse cannot pass "--help" through a sub-parser's REMAINDER; bench parses its own topics.
        from core.cli import bench

        args = argparse.Namespace(func=lambda _a: bench.main(argv[1:]))
    else:
        args = parser.parse_args(argv)
    return _run(args)


def _run(args: argparse.Namespace, stop_signals: bool = True) -> int:
    from contextlib import nullcontext

    from core.cli._engine_run import stop_signals_as_interrupt

    # SIGTERM and SIGHUP end any command as Ctrl-C does (an e-stop where an engine runs), from
    # its first line: their default kills the process with the servos under torque.
    guard = stop_signals_as_interrupt() if stop_signals else nullcontext()
    try:
        with guard:
            return int(args.func(args) or 0)
    except UPGError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        # a missing file, a full disk, a read-only folder: the file and the reason, not a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        _stop_engines(getattr(exc, "reason", "Ctrl-C"))
        try:      # after SIGHUP the terminal may be gone: writing to it fails
            print(f"interrupted: {exc.reason}" if hasattr(exc, "reason") else "interrupted", file=sys.stderr)
        except OSError:
            pass
        return 130


def _stop_engines(reason: str) -> None:
    """An interrupt no command handled: any engine still running gets the emergency stop (torque off)."""
    engine_module = sys.modules.get("core.playback.engine")   # never imported: no engine ran
    if engine_module is not None and engine_module.shut_down_running_engines(reason):
        try:
            print(f"EMERGENCY STOP: {reason}: the engine was stopped and shut down (torque off)", flush=True)
        except OSError:   # the terminal is gone after SIGHUP
            pass
