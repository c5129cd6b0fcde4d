"""Shared fixtures. Tests needing the real recordings skip when ../shared is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
#: The offscreen platform's one screen is 800x800; the GUI tests model a desktop (the control room
#: opens at 1600x1000 where the screen has room: app.main_window.first_run_size), so they get a
#: 1920x1080 screen. Smaller screens are tested in a child process (test_app_small_screen).
OFFSCREEN_DESKTOP = Path(__file__).resolve().parent / "data" / "offscreen_1920x1080.json"
if os.environ["QT_QPA_PLATFORM"] == "offscreen":
    os.environ["QT_QPA_PLATFORM"] = f"offscreen:configfile={OFFSCREEN_DESKTOP}"
os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parent.parent
MSR_DIR = REPO.parent / "shared" / "data" / "msr_action3d"
BANDAI_DIR = REPO.parent / "shared" / "data" / "bandai_waves"


@pytest.fixture(scope="session")
def msr_dir() -> Path:
    """Folder of the real MSR Action3D recordings (skip with a reason if absent)."""
    if not MSR_DIR.is_dir() or not any(MSR_DIR.glob("*_skeleton3D.txt")):
        pytest.skip(f"real recordings not found at {MSR_DIR} (needs the project's ../shared/data)")
    return MSR_DIR


@pytest.fixture(scope="session")
def msr_files(msr_dir: Path) -> list[Path]:
    """All MSR skeleton files, sorted."""
    return sorted(msr_dir.glob("*_skeleton3D.txt"))


@pytest.fixture(scope="session")
def bandai_files() -> list[Path]:
    """All Bandai waving BVH files, sorted (skip with a reason if absent)."""
    files = sorted(BANDAI_DIR.glob("*.bvh"))
    if not files:
        pytest.skip(f"real BVH recordings not found at {BANDAI_DIR} (needs the project's ../shared/data)")
    return files


@pytest.fixture
def bioloid():
    """The built-in Bioloid robot profile."""
    from core.robot import load_profile

    return load_profile("bioloid")


@pytest.fixture
def emu():
    """An 18-servo AX-12A emulator (protocol 1.0) on a pseudo-terminal (SCHED_FIFO where allowed:
    on a loaded machine it answers as promptly as servos do)."""
    from core.io.dynamixel.emulator import ServoEmulator

    with ServoEmulator(protocol=1, ids=range(1, 19), return_delay_us=0, realtime=True) as e:
        yield e
