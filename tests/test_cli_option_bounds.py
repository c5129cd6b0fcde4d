"""Option bounds of mirror, play, show, train and render: refused by the argument parser, before any work.

Every refusal is one line naming the option and its range, exit code 2, and happens before a source, sink,
library or learner is touched (the learner is replaced by one that fails the test if it is reached).
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

from core.cli import build_parser, main

REPO = Path(__file__).resolve().parent.parent


def refused(capsys, *argv: str) -> str:
    """Run the command line; assert argparse refused it (exit 2); return the error line."""
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    assert exc.value.code == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "error:" in ln]
    assert len(lines) == 1, lines
    return lines[0]


# --- mirror --watchdog ------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["-1", "nan", "inf", "1e9", "0", "2.5"])
def test_mirror_refuses_a_watchdog_outside_0_to_2_s(capsys, value):
    line = refused(capsys, "mirror", "--source", "demo://", "--sink", "mujoco", "--seconds", "1", "--watchdog", value)
    assert "--watchdog must be above 0 and at most 2" in line and "Traceback" not in line


def test_mirror_takes_a_watchdog_up_to_2_s():
    from core.cli.mirror import MAX_WATCHDOG_S

    args = build_parser().parse_args(["mirror", "--sink", "mujoco", "--watchdog", "2"])
    assert args.watchdog == MAX_WATCHDOG_S == 2.0
    assert build_parser().parse_args(["mirror", "--sink", "mujoco"]).watchdog == 0.2


# --- play --tempo / --amplitude / --offset, sink latency ---------------------------------------------------

@pytest.mark.parametrize("option, value, wanted", [
    ("--tempo", "1e9", "--tempo must be between 0.25 and 2"),
    ("--tempo", "0.1", "--tempo must be between 0.25 and 2"),
    ("--tempo", "nan", "--tempo must be between 0.25 and 2"),
    ("--amplitude", "1e9", "--amplitude must be between 0 and 2"),
    ("--amplitude", "-0.5", "--amplitude must be between 0 and 2"),
    ("--offset", "1e9", "--offset must be between -30 and 30"),
    ("--offset", "-31", "--offset must be between -30 and 30"),
    ("--offset", "inf", "--offset must be between -30 and 30"),
])
def test_play_refuses_modulation_outside_the_sliders_range(capsys, tmp_path, option, value, wanted):
    line = refused(capsys, "play", str(tmp_path / "absent.json"), "--sink", "mujoco", option, value)
    assert wanted in line                     # refused before the (absent) motion file is read


def test_play_takes_the_ends_of_each_range():
    args = build_parser().parse_args(["play", "m.json", "--sink", "mujoco", "--tempo", "0.25", "--amplitude", "2",
                                      "--offset", "-30"])
    assert (args.tempo, args.amplitude, args.offset) == (0.25, 2.0, -30.0)


def _gui_slider_ranges() -> dict[str, tuple[float, float]]:
    """The Transport's SLIDERS, read from its source (importing it needs Qt)."""
    tree = ast.parse((REPO / "app" / "widgets" / "transport.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "SLIDERS" for t in node.targets):
            sliders = ast.literal_eval(node.value)
            return {name: (lo * scale, hi * scale) for name, (lo, hi, _default, scale, _unit) in sliders.items()}
    raise AssertionError("SLIDERS not found in app/widgets/transport.py")


def test_play_ranges_are_the_gui_sliders():
    from core.cli.play import AMPLITUDE_RANGE, OFFSET_RANGE_DEG, TEMPO_RANGE

    gui = _gui_slider_ranges()
    for name, ours in (("amplitude", AMPLITUDE_RANGE), ("tempo", TEMPO_RANGE), ("offset", OFFSET_RANGE_DEG)):
        assert all(math.isclose(a, b) for a, b in zip(gui[name], ours)), (name, gui[name], ours)


@pytest.mark.parametrize("latency", ["inf", "nan", "1e9", "256"])
def test_a_sink_latency_must_be_finite_and_at_most_255_ms(latency):
    from core.cli.play import SinkSpecError, parse_sink_spec

    with pytest.raises(SinkSpecError, match="latency_ms must be a number between 0 and 255"):
        parse_sink_spec(f"dynamixel:/dev/ttyUSB0,latency_ms={latency}")
    assert parse_sink_spec("dynamixel:/dev/ttyUSB0,latency_ms=100")[2] == {"latency_ms": "100"}


# --- show --envelope ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("spec, wanted", [
    ("l_elbow,gain=1e6", "gain must be between -1000 and 1000"),
    ("l_elbow,gain=-1e6", "gain must be between -1000 and 1000"),
    ("l_elbow,max=1e9", "max must be between -180 and 180"),
    ("l_elbow,min=nan", "min must be between -180 and 180"),
    ("l_elbow,offset=inf", "offset must be between -180 and 180"),
    ("l_elbow,release=100", "release must be between 0 and 10"),
])
def test_show_refuses_an_envelope_outside_its_ranges(capsys, tmp_path, spec, wanted):
    line = refused(capsys, "show", f"{tmp_path / 'absent.upglib'}::x", "--sink", "mujoco", "--envelope", spec)
    assert "--envelope" in line and wanted in line
    assert not (tmp_path / "absent.upglib").exists()


def test_show_takes_the_documented_envelope():
    args = build_parser().parse_args(["show", "l.upglib::x", "--sink", "mujoco",
                                      "--envelope", "l_elbow,gain=300,max=40"])
    assert args.envelope == "l_elbow,gain=300,max=40"


# --- train --seed, -o LIB::NAME ----------------------------------------------------------------------------

@pytest.fixture
def no_learning(monkeypatch):
    """Fail the test if the learner is reached: every refusal below must come before the training."""
    import core.optim.base

    def fit(*_args, **_kwargs):
        raise AssertionError("trained before the output was checked")

    monkeypatch.setattr(core.optim.base, "fit", fit)


def test_train_refuses_a_negative_seed(capsys, tmp_path, no_learning):
    line = refused(capsys, "train", "demo://?seconds=2", "--seed", "-1", "-o", str(tmp_path / "m.json"))
    assert "--seed must be >= 0" in line and "learner" not in line
    assert not (tmp_path / "m.json").exists()


@pytest.mark.parametrize("target, wanted", [("good.upglib::", "LIB::NAME"),
                                            ("good.upglib:: padded ", "leading or trailing blanks"),
                                            ("no/such/folder/good.upglib::m", "does not exist")])
def test_train_checks_a_library_output_before_training(capsys, tmp_path, no_learning, target, wanted):
    code = main(["train", "demo://?seconds=2", "-o", str(tmp_path / target)])
    err = capsys.readouterr().err
    assert code == 2 and wanted in err, err
    assert list(tmp_path.iterdir()) == []                  # nothing written


def test_train_refuses_a_damaged_library_before_training(capsys, tmp_path, no_learning):
    lib = tmp_path / "damaged.upglib"
    lib.write_bytes(b"not a library at all")
    code = main(["train", "demo://?seconds=2", "-o", f"{lib}::wave"])
    err = capsys.readouterr().err
    assert code == 2 and "damaged.upglib" in err and "not a motion library" in err, err
    assert lib.read_bytes() == b"not a library at all" and sorted(tmp_path.iterdir()) == [lib]


def test_train_still_stores_into_a_good_library(capsys, tmp_path):
    from core.io.library import Library

    lib = tmp_path / "good.upglib"
    Library(path=lib).save()
    assert main(["train", "demo://?seconds=2", "--seed", "3", "-o", f"{lib}::wave"]) == 0, capsys.readouterr().err
    assert Library.load(lib).get("wave").model is not None


# --- render --width / --height -----------------------------------------------------------------------------

@pytest.mark.parametrize("option, value, wanted", [("--width", "100000", "too large"),
                                                   ("--height", "4097", "too large"), ("--width", "8", "too small")])
def test_render_refuses_a_frame_size_the_offscreen_buffer_cannot_take(capsys, tmp_path, option, value, wanted):
    line = refused(capsys, "render", "demo", "-o", str(tmp_path / "r.png"), option, value)
    assert f"{option} {value}: the frame size is {wanted}" in line and "16-4096 pixels" in line
    assert "EGL" not in line and "osmesa" not in line.lower()
    assert not (tmp_path / "r.png").exists()


def test_render_takes_4k():
    args = build_parser().parse_args(["render", "demo", "-o", "r.mp4", "--width", "4096", "--height", "2160"])
    assert (args.width, args.height) == (4096, 2160)
