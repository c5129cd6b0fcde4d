"""``python -m app`` / ``upg-puppetry``: the control room.

    python -m app                          the demo: demo performer, MuJoCo preview, servo emulator
    python -m app --port /dev/ttyUSB0      real servos (the port is remembered)
    python -m app --screenshot OUT.png [--after S]   render the window after S s of the demo, exit
    python -m app --bench [--seconds S] [--json OUT]   idle CPU, GUI stalls under a busy core, fast-train latency
"""

from __future__ import annotations

import argparse
import os
import sys

#: ``--source`` kinds (app.live_feed.SOURCE_KINDS, repeated so --help does not import the app).
SOURCE_KIND_CHOICES = ("demo", "file", "osc", "udp", "camera")
ORGANIZATION = "UPG Puppetry"
APPLICATION = "control room"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="upg-puppetry", description="UPG Puppetry control room (Qt).")
    p.add_argument("--port", help="servo port: a serial device, 'emulator' (default) or 'none'")
    p.add_argument("--library", help="motion library to open (default: the last one)")
    p.add_argument("--robot", help="robot profile name or path (default: the last one, else bioloid)")
    p.add_argument("--source", choices=SOURCE_KIND_CHOICES,
                   help="live source kind at start (default: the last one used, else demo)")
    p.add_argument("--no-demo-motion", action="store_true",
                   help="do not train and loop the built-in demo motion when the library is empty")
    p.add_argument("--settings", metavar="FILE.ini",
                   help="keep settings in this INI file instead of the user's (tests, screenshots)")
    p.add_argument("--screenshot", metavar="OUT.png", help="save a screenshot of the window and exit")
    p.add_argument("--after", type=float, default=8.0, metavar="S",
                   help="seconds of demo before the screenshot (default 8)")
    p.add_argument("--size", default="1600x1000", type=_window_size,
                   help="window size for --screenshot / --bench (WxH)")
    p.add_argument("--train", metavar="METHOD",
                   help="once the demo motion is trained, train it again with METHOD (e.g. enac), so a "
                        "--screenshot shows a training run")
    p.add_argument("--bench", action="store_true", help="measure GUI stalls and redraw rate, then exit")
    p.add_argument("--seconds", type=float, default=15.0, help="--bench: seconds per measured phase (default 15)")
    p.add_argument("--json", metavar="OUT", help="--bench: also write the figures to this JSON file")
    return p


def _window_size(text: str) -> tuple[int, int]:
    """``WxH`` in positive whole pixels as ``(w, h)`` (argparse type: a bad value is a usage error, not a traceback)."""
    w, sep, h = text.lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit() and int(w) > 0 and int(h) > 0):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 1600x1000, got {text!r}")
    return int(w), int(h)


def make_settings(path: str | None):
    from PySide6.QtCore import QSettings

    if path:
        return QSettings(path, QSettings.IniFormat)
    return QSettings(QSettings.IniFormat, QSettings.UserScope, ORGANIZATION, APPLICATION)


def create_window(args: argparse.Namespace, settings=None):
    """Build the model and window from the arguments and remembered settings; start the demo."""
    from app.main_window import MainWindow
    from app.model import AppModel

    from core.errors import UPGError
    from core.robot import load_profile

    settings = settings if settings is not None else make_settings(args.settings)
    robot = args.robot or str(settings.value("robot/profile", "bioloid") or "bioloid")
    remembered_broken = None
    try:
        profile = load_profile(robot)
        profile.arm_chains()            # its arm chains too: one that cannot work is said at start
    except UPGError as exc:
        if args.robot:
            raise                      # asked for on the command line: main() says why and exits
        # a remembered profile file that was moved or broken must not stop the control room from starting
        remembered_broken = (f"the remembered robot profile cannot be loaded ({exc}); using bioloid, and the "
                             "servos of the remembered port are not connected (the Bioloid's calibration is not "
                             "theirs): choose the robot with --robot, then connect")
        profile = load_profile("bioloid")
    model = AppModel(profile)
    model.training_process.warm_up()   # the learners' process starts now, not on the first click
    window = MainWindow(model, settings)
    if remembered_broken:
        model.report_error(remembered_broken)
    library = args.library or settings.value("library/last")
    if library and os.path.exists(str(library)):
        model.open_library(str(library))
    elif args.library:
        # a mistyped path must not look like an empty library that was opened
        model.report_error(f"--library {args.library}: no such file; an empty, unsaved library is open "
                           "(Save as... writes one)")
    elif library:
        model.statusMessage.emit(f"the last library, {library}, is gone: an empty, unsaved library is open")
    port = args.port if args.port is not None else (settings.value("servo/port") or "emulator")
    port = None if str(port).lower() == "none" else str(port)
    if remembered_broken and args.port is None and port != "emulator":
        port = "emulator"      # never drive a remembered real robot with another robot's calibration
    def demo_motion():
        # After the sinks are open: training while the servo bus is being probed slows the probe.
        if not args.no_demo_motion and len(model.library) == 0:
            model.seed_demo_motion(play=True)

    if args.source:
        source, argument = args.source, ""
    else:       # the live source of the last run (a UDP stream, a camera), else the demo performer
        source = str(settings.value("source/kind") or "demo")
        argument = str(settings.value("source/argument") or "")
        if source not in SOURCE_KIND_CHOICES:
            source, argument = "demo", ""
    model.start_demo(port=port, source=source, then=demo_motion, argument=argument)
    if getattr(args, "train", None):
        def train_again():
            model.trainingEnded.disconnect(train_again)
            from core.optim.base import default_settings

            window.optimiser.set_method(args.train)
            model.train(args.train, default_settings(args.train))
        model.trainingEnded.connect(train_again)
    return model, window


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not os.environ.get("QT_QPA_PLATFORM") and not _has_display():
        if args.screenshot or args.bench:
            # Nothing is shown in these modes: render offscreen on a machine without a screen.
            os.environ["QT_QPA_PLATFORM"] = "offscreen"
        else:
            print("error: no display found (DISPLAY / WAYLAND_DISPLAY unset), so the control room cannot open "
                  "a window.\n  Run it in a desktop session, under `xvfb-run -a python3 -m app`, or render "
                  "the demo offscreen: python3 -m app --screenshot demo.png", file=sys.stderr)
            return 2
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setOrganizationName(ORGANIZATION)
    app.setApplicationName(APPLICATION)
    from core.errors import UPGError

    if args.train:
        from core.optim.base import learners

        if args.train not in learners():
            print(f"error: --train {args.train!r}: learners are {', '.join(sorted(learners()))}", file=sys.stderr)
            return 2
    try:
        model, window = create_window(args)
    except UPGError as exc:            # a bad --robot: said plainly, not as a traceback
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.screenshot or args.bench:
        w, h = args.size
        window.use_size(w, h)
    window.show()
    if args.bench:
        from app.bench import GuiBench

        bench = GuiBench(window, seconds=args.seconds)
        bench.start()
        try:
            rc = app.exec()
        finally:
            bench.close()
        window.shutdown()
        print(bench.report())
        if args.json:
            bench.write_json(args.json)
        return rc
    if args.screenshot:
        def shoot():
            window.grab().save(args.screenshot)
            print(f"wrote {args.screenshot}")
            window.shutdown()
            app.quit()
        QTimer.singleShot(int(args.after * 1000), shoot)
    from app import stop_signals

    signals = stop_signals.install(window)   # Ctrl-C, kill, a closed terminal: e-stop, then close
    try:
        rc = app.exec()
    finally:
        signals.uninstall()
    window.shutdown()
    return rc


if __name__ == "__main__":
    sys.exit(main())
